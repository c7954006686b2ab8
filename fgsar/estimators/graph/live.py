"""Live estimation: :class:`OnlineEstimator`, the iSAM2 (or fixed-lag) estimator fed sample by sample."""

from __future__ import annotations

import numpy as np

from fgsar.data.mission import Mission
from fgsar.errors import FgsarError
from fgsar.estimators.graph.builder import GraphBuilder
from fgsar.estimators.graph.online import _Tracker, link_horizon_s
from fgsar.estimators.graph.options import GraphOptions
from fgsar.models import imu_spikes
from fgsar.models.noise import RECEIVERS


class _Grow:
    """An append-only array with amortized O(1) appends and O(1) views."""

    def __init__(self, tail_shape, dtype=float):
        self.a = np.zeros((16, *tail_shape), dtype=dtype)
        self.n = 0

    def extend(self, rows):
        rows = np.asarray(rows, dtype=self.a.dtype).reshape((-1, *self.a.shape[1:]))
        while self.n + rows.shape[0] > self.a.shape[0]:
            self.a = np.concatenate([self.a, np.zeros_like(self.a)])
        self.a[self.n : self.n + rows.shape[0]] = rows
        self.n += rows.shape[0]

    def view(self):
        return self.a[: self.n]


class OnlineEstimator:
    """Live estimation for users who feed data as it arrives (iSAM2, or fixed-lag).

    Feed the IMU, baro and SAR samples up to each GNSS epoch, then the epoch; each
    :meth:`add_gnss` returns the estimate at that epoch with its covariance (the same
    answer :func:`isam2` gives at that epoch when the samples sit at the epochs, tested).
    Times are mission seconds; arrays as in the Mission file (``docs/mission-format.md``).

    ``receiver``, ``spec``, ``alignment``, ``targets``, ``base_position_e_m``: as the Mission's
    fields (the alignment at the first GNSS epoch; the base for dgps/cpgps).
    """

    def __init__(self, receiver, spec, alignment, targets, channels, base_position_e_m=None,
                 options: GraphOptions = GraphOptions(), fixed_lag=False, name="live"):
        if receiver not in RECEIVERS:
            raise FgsarError(f"online: receiver {receiver!r}; expected one of {', '.join(RECEIVERS)}")
        if RECEIVERS[receiver].differential and base_position_e_m is None:
            raise FgsarError(f"online: {receiver} needs the reference station's position (base_position_e_m)")
        self.receiver, self.spec, self.alignment, self.targets = receiver, spec, alignment, targets
        self.base = None if base_position_e_m is None else np.asarray(base_position_e_m, float)
        self.options, self.fixed_lag, self.name = options, fixed_lag, name
        self.m = channels
        self.imu_t = _Grow(())
        self.imu_t.extend([alignment.time_s])
        self.dth, self.dv = _Grow((3,)), _Grow((3,))
        self._imu_screened = 0  # IMU samples screened for spikes (``_screen_imu``)
        self.baro_t, self.baro_h = _Grow(()), _Grow(())
        self.sar_t, self.sar_id, self.sar_r, self.sar_rr = _Grow(()), _Grow((), np.int64), _Grow(()), _Grow(())
        self.sar_c = _Grow((), np.int64)
        self.g_t, self.g_id = _Grow(()), _Grow((channels,), np.int64)
        self.obs = {side: {"pseudorange_m": _Grow((channels,)), "carrier_phase_m": _Grow((channels,)),
                           "sv_position_e_m": _Grow((channels, 3))} for side in ("rover", "base")}
        self.builder = None
        self.tracker = None
        self.last = None

    def add_imu(self, time_s, dtheta_b_rad, dv_b_mps):
        """IMU increments ending at ``time_s`` (k,), each over the interval since the previous sample."""
        t = np.atleast_1d(np.asarray(time_s, float))
        prev = self.imu_t.view()[-1]
        if not (np.all(np.isfinite(t)) and t[0] > prev and np.all(np.diff(t) > 0)):
            raise FgsarError(f"online: IMU times must increase from {prev:.6f} s")
        d1, d2 = np.asarray(dtheta_b_rad, float).reshape(-1, 3), np.asarray(dv_b_mps, float).reshape(-1, 3)
        if d1.shape[0] != t.size or d2.shape[0] != t.size or not (np.all(np.isfinite(d1)) and np.all(np.isfinite(d2))):
            raise FgsarError("online: IMU increments must be finite, one row (3) per time")
        self.imu_t.extend(t)
        self.dth.extend(d1)
        self.dv.extend(d2)

    def add_baro(self, time_s, altitude_m):
        if not np.isfinite(altitude_m):
            raise FgsarError(f"online: baro altitude at {time_s:.3f} s is not finite")
        self.baro_t.extend([time_s])
        self.baro_h.extend([altitude_m])

    def add_sar(self, time_s, target_id, range_m, range_rate_mps, collection_id=0):
        if int(target_id) not in set(int(x) for x in self.targets.target_id):
            raise FgsarError(f"online: SAR look at {time_s:.3f} s is at target {target_id}, which has no prior")
        self.sar_t.extend([time_s])
        self.sar_id.extend([int(target_id)])
        self.sar_r.extend([range_m])
        self.sar_rr.extend([range_rate_mps])
        self.sar_c.extend([int(collection_id)])

    def add_gnss(self, time_s, sv_id, pseudorange_m, carrier_phase_m, sv_position_e_m,
                 base_pseudorange_m=None, base_carrier_phase_m=None, base_sv_position_e_m=None):
        """One GNSS epoch (channels as in the Mission); returns the estimate at it (a dict)."""
        self.g_t.extend([time_s])
        self.g_id.extend([sv_id])
        for side, vals in (("rover", (pseudorange_m, carrier_phase_m, sv_position_e_m)),
                           ("base", (base_pseudorange_m, base_carrier_phase_m, base_sv_position_e_m))):
            for key, v in zip(("pseudorange_m", "carrier_phase_m", "sv_position_e_m"), vals):
                shape = self.obs[side][key].a.shape[1:]
                self.obs[side][key].extend(np.full(shape, np.nan) if v is None else v)
        repaired = self._screen_imu()
        mission = self._mission()
        if self.builder is None:  # the samples are checked as they arrive (a Mission's checks need a whole file)
            self.builder = GraphBuilder(mission, self.options,
                                        link_horizon_s=link_horizon_s(self.spec, self.fixed_lag), watch_imu=True)
            self.tracker = _Tracker(self.builder, self.options, self.fixed_lag)
        else:
            self.builder.extend(mission)
        self.builder.imu_repaired += repaired
        self.last = self.tracker.process(self.builder.n - 1)
        return self.last

    def _screen_imu(self):
        """Repair spikes in the IMU samples fed since the last epoch (``imu_spikes``, with the
        gate), in this estimator's own buffers; the last samples' windows end at the newest sample.
        A burst (``imu_spikes._bursts``) is repaired when both its edges have been fed by the same
        epoch; one that runs on past the epoch is integrated as it is and left to the IMU watch
        (a Mission's estimators see it whole). Returns the count repaired."""
        n, done = self.dth.n, self._imu_screened
        self._imu_screened = n
        if self.options.gate_sigma is None or n == done:
            return 0
        lo = max(done - imu_spikes.HALF_WINDOW_SAMPLES, 0)
        dth, dv, mask = imu_spikes.repaired(self.imu_t.view()[lo:], self.dth.view()[lo:], self.dv.view()[lo:],
                                            self.spec, start=done - lo)
        self.dth.a[lo:n], self.dv.a[lo:n] = dth, dv
        return int(mask.sum())

    def current(self):
        """The latest estimate (None before the first GNSS epoch)."""
        return self.last

    def _mission(self):
        from fgsar.data.mission import BaroData, GnssData, ImuData, ReceiverObs, SarData

        obs = {side: ReceiverObs(**{k: g.view() for k, g in d.items()}) for side, d in self.obs.items()}
        return Mission(
            name=self.name, receiver=self.receiver, start_time_utc="",
            imu=ImuData(self.imu_t.view(), self.dth.view(), self.dv.view()),
            baro=BaroData(self.baro_t.view(), self.baro_h.view()),
            gnss=GnssData(self.g_t.view(), self.g_id.view(), obs["rover"], obs["base"] if self.base is not None else None,
                          self.base),
            sar=SarData(self.sar_t.view(), self.sar_id.view(), self.sar_r.view(), self.sar_rr.view(), self.sar_c.view()),
            targets=self.targets, alignment=self.alignment, spec=self.spec,
        )
