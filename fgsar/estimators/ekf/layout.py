"""The EKF's state vector: indices of its blocks, and the SAR collections' bias slots."""

from __future__ import annotations

import numpy as np

from fgsar.models.noise import Receiver


def _collection_slots(time_s, coll):
    """A bias slot for each SAR sample's collection: collections whose time spans overlap get
    different slots (interval colouring, greedy by start); returns (slot per sample, slot count)."""
    if time_s.size == 0:
        return np.zeros(0, dtype=int), 1
    ids = np.unique(coll)
    span = {int(c): (time_s[coll == c].min(), time_s[coll == c].max()) for c in ids}
    free_at, slot_of = [], {}
    for c in sorted(span, key=lambda c: span[c][0]):
        t0, t1 = span[c]
        for i, t_free in enumerate(free_at):
            if t_free < t0:
                slot_of[c], free_at[i] = i, t1
                break
        else:
            slot_of[c] = len(free_at)
            free_at.append(t1)
    return np.array([slot_of[int(c)] for c in coll], dtype=int), max(1, len(free_at))


class _Layout:
    """Indices of the state vector."""

    def __init__(self, receiver: Receiver, channels, n_targets, imu_bias, range_bias, station_tropo, n_sats, sar_bias=4,
                 sar_slots=1):
        i = 0

        def take(k):
            nonlocal i
            s = slice(i, i + k)
            i += k
            return s

        self.p, self.v, self.psi = take(3), take(3), take(3)
        self.baro = take(1)
        self.fd = take(1)
        self.gb = take(3) if imu_bias else None
        self.ab = take(3) if imu_bias else None
        self.clock = take(2) if receiver.has_clock else None
        self.amb = take(channels) if receiver.carrier else None
        # One correlated range-error state per satellite (not per channel): a satellite that
        # leaves the tracked set and comes back brings back the same error.
        self.rbias = take(n_sats) if range_bias else None
        # Station troposphere zenith residual (dgps, cpgps): one state shared by all channels.
        self.trop = take(1) if receiver.differential and station_tropo else None
        # SAR biases: ``sar_bias`` states per slot; a slot serves one collection at a time.
        self.sar_slots = [take(sar_bias) for _ in range(sar_slots)]
        self.sar = self.sar_slots[0]
        self.targets = [take(3) for _ in range(n_targets)]
        self.n = i
        self.n_ins = 11 + (6 if imu_bias else 0)
