"""GTSAM factors for the fgsar graph (this package depends on gtsam and numpy only).

Variables, all in ECEF and SI units (keys from :mod:`factors.keys`):
``X(k)`` Pose3 of the IMU (rotation C_eb, translation r_e), ``V(k)`` velocity,
``B(k)`` IMU bias, ``C(k)`` receiver clock bias (s, as GTSAM's GNSS factors
expect) and ``D(k)`` its drift (s/s), ``R(k, j)`` per-channel correlated range
error (m), ``W(k)`` station troposphere zenith residual (m), ``H(k)`` baro
error (s, in a clock slot), ``N(a)`` float single-difference ambiguity of tracking arc
``a`` (cycles: the C++ factor multiplies by the wavelength, measured), ``T(id)``
target position (Point3), ``S(c)`` the SAR biases of collection c (vector: dr_CL m, dC ppm,
dr_D m/s, dF ppm);
``Z(k)`` a variable held at zero for an unused factor slot at epoch k; cpgps:
``I(k, j)`` single-difference ionosphere (m), ``M(k, j)`` carrier bias (ambiguity
plus atmosphere, cycles) and ``G(k, j)`` code atmosphere (m) of channel j.

How each measurement is evaluated (see ``gtsam.md``: a Python ``CustomFactor``
inside GTSAM's optimizers costs time proportional to the whole graph on every
call, so per-epoch factors are built-in C++ factors):

- INS: ``ImuFactor`` with gravity per interval (Earth rate and Coriolis removed from
  the increments, ``factors.imu``) and a segment-wise constant bias variable;
- GPS: ``UndifferencedPseudorangeFactorArm``, ``DoubleDifferenceCarrierPhaseFactorArm``,
  ``DoubleDifferencePseudorangeFactorArm`` (C++);
- baro: a C++ pseudorange factor from the centre of curvature of the prime
  vertical (``factors.baro``);
- process models: exact linear factors (``JacobianFactor`` in a
  ``LinearContainerFactor``), evaluated in C++;
- SAR range and range rate: the samples of a collection between two keyframes as one
  pre-linearized linear factor (``factors.sar``), evaluated in C++; no ``CustomFactor``
  is left in the graph.
"""
