"""Physical constants, written once. Imports nothing (``factors/`` may import this module only).

WGS-84 values from NIMA TR8350.2 (3rd ed., 2000), Table 3.1; GPS signal values from IS-GPS-200.
"""

#: Speed of light in vacuum (m/s), exact (SI; IS-GPS-200 20.3.4.3).
C_MPS = 299792458.0
#: GPS L1 carrier frequency (Hz), IS-GPS-200 3.3.1.1.
L1_HZ = 1575.42e6
#: GPS L1 carrier wavelength (m).
L1_WAVELENGTH_M = C_MPS / L1_HZ
#: WGS-84 semi-major axis (m), TR8350.2 Table 3.1.
WGS84_A_M = 6378137.0
#: WGS-84 flattening (-), TR8350.2 Table 3.1 (1/f = 298.257223563).
WGS84_F = 1.0 / 298.257223563
#: WGS-84 first eccentricity squared (-).
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
#: WGS-84 Earth rotation rate (rad/s), TR8350.2 Table 3.1.
OMEGA_IE_RPS = 7.292115e-5
#: WGS-84 gravitational constant GM including the atmosphere (m^3/s^2), TR8350.2 Table 3.1.
GM_M3PS2 = 3.986004418e14
