"""SAR collection factors: the samples of a collection as pre-linearized rows, evaluated in C++.

A SAR collection brings hundreds of range / range-rate samples. A Python ``CustomFactor`` per
sample would cost time proportional to the whole graph at every call inside GTSAM's optimizers
(``shared/reference/gtsam.md``), so the samples between two keyframes become one linear factor:
the builder linearizes the measurement model (``fgsar.models.measurements``: the same functions as the
EKF's) at its guess of the state, and :func:`collection_factor` whitens, compresses (QR: at most
as many rows as the factor has unknowns) and wraps the rows in a ``LinearContainerFactor`` at
that guess. The graph re-linearizes these factors where it re-linearizes the IMU factors (the
batch smoother's outer iterations), by building them again at the new solution.

Variables of a factor: the pose and velocity of the keyframe before the samples (tangent space
``[omega_b, t_b]`` of ``Pose3``, then ECEF velocity), the target (ECEF point) and the
collection's SAR bias vector.
"""

from __future__ import annotations

import gtsam
import numpy as np

from factors import linear


def collection_factor(terms, residual, sigmas, linearization_point):
    """One linear factor for the samples of a collection between two keyframes.

    Parameters
    ----------
    terms : list of (key, A)  with A of shape (m, dim)  d h / d delta of each variable
    residual : (m,)  measured minus predicted at the linearization point
    sigmas : (m,)  measurement noise of each row
    linearization_point : gtsam.Values  holding every key of ``terms``
    """
    w = 1.0 / np.asarray(sigmas, dtype=float)
    A = np.hstack([np.asarray(a, dtype=float) for _, a in terms]) * w[:, None]
    b = np.asarray(residual, dtype=float) * w
    n_cols = A.shape[1]
    if A.shape[0] > n_cols:  # the same information in at most n_cols rows: R x = Q' b
        q, r = np.linalg.qr(A)
        A, b = r, q.T @ b
    blocks, col = [], 0
    for key, a in terms:
        dim = np.shape(a)[1]
        blocks.append((key, A[:, col : col + dim]))
        col += dim
    return linear.block_factor(blocks, b, linearization_point)


def height_factor(target_key, target_e_m, up_e, height_m, terrain_height_m, sigma_m):
    """The terrain height at a target: ``up . delta_t = terrain - height(t0)``, sigma ``sigma_m``
    (the height of an ECEF point is linear to 1 mm over a 100 m move: curvature 1 / 6,400 km)."""
    at = gtsam.Values()
    at.insert(target_key, gtsam.Point3(*np.asarray(target_e_m, dtype=float)))
    jf = gtsam.JacobianFactor(target_key, np.asarray(up_e, dtype=float).reshape(1, 3) / sigma_m,
                              np.array([(terrain_height_m - height_m) / sigma_m]), gtsam.noiseModel.Unit.Create(1))
    return gtsam.LinearContainerFactor(jf, at)
