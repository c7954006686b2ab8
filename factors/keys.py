"""Variable keys of the fgsar graph."""

from __future__ import annotations

import gtsam

_CHANNEL_STRIDE = 64  # channels per epoch in a combined (epoch, channel) key


def X(k):  # noqa: N802 - GTSAM's key naming
    return gtsam.symbol("x", k)


def V(k):  # noqa: N802
    return gtsam.symbol("v", k)


def B(k):  # noqa: N802
    return gtsam.symbol("b", k)


def C(k):  # noqa: N802
    return gtsam.symbol("c", k)


def D(k):  # noqa: N802
    return gtsam.symbol("d", k)


def R(k, j):  # noqa: N802
    return gtsam.symbol("r", k * _CHANNEL_STRIDE + j)


def W(k):  # noqa: N802
    return gtsam.symbol("w", k)


def H(k):  # noqa: N802
    return gtsam.symbol("h", k)


_ARC_STRIDE = 1 << 24  # ambiguity arcs per copy number in an (arc, copy) key


def N(a, copy=0):  # noqa: N802 - float ambiguity of arc a (cycles); copy c > 0: its c-th span's variable
    if not 0 <= a < _ARC_STRIDE:
        raise ValueError(f"ambiguity arc {a}: at most {_ARC_STRIDE} arcs")
    return gtsam.symbol("n", copy * _ARC_STRIDE + a)


def T(target_id):  # noqa: N802
    return gtsam.symbol("t", target_id)


def S(k=0):  # noqa: N802
    return gtsam.symbol("s", k)


def Z(k):  # noqa: N802 - a variable held at zero by a tight prior, for an unused factor slot at epoch k
    return gtsam.symbol("z", k)


def I(k, j):  # noqa: N802, E743 - single-difference ionosphere of channel j at epoch k (m), cpgps
    return gtsam.symbol("i", k * _CHANNEL_STRIDE + j)


def M(k, j):  # noqa: N802 - carrier-phase bias of channel j at epoch k: ambiguity plus atmosphere (cycles)
    return gtsam.symbol("m", k * _CHANNEL_STRIDE + j)


def G(k, j):  # noqa: N802 - code atmosphere of channel j at epoch k (m), cpgps
    return gtsam.symbol("g", k * _CHANNEL_STRIDE + j)
