"""A guess of the aircraft state at a keyframe."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from factors import keys as K


@dataclass
class Nav:
    """A guess of the aircraft state at a keyframe (ECEF)."""

    C_eb: np.ndarray
    r_e: np.ndarray
    v_e: np.ndarray

    @classmethod
    def from_values(cls, values, k):
        pose = values.atPose3(K.X(k))
        return cls(pose.rotation().matrix(), pose.translation(), values.atVector(K.V(k)))
