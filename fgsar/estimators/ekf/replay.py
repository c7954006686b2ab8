"""The EKF's bounded replay: checkpoints of the loop's state at GNSS epochs, and one run's
epochs since a checkpoint processed again with its navigation covariance widened on named
intervals (the IMU watch's repair, ``imu_watch``; the filter's counterpart of the graph making a
faulty interval's factor again).

A checkpoint holds, after a GNSS epoch's updates, the navigation state, the error state and its
covariance, and every piece of the filter's per-run bookkeeping (the screens' references and
pending verdicts, the counters). A replay of run r from epoch a to the current epoch restores
checkpoint a for all runs (the filter's arrays are stacked over runs), processes the events
since a again with the widening added to run r's covariance at the named epochs, and keeps the
result for run r only: the other runs' state and bookkeeping are put back as they were. What a
replay does not redo: the Estimate's record of epochs a .. k-1 (the online estimates, as the
filter gave them then), the innovations' record and the cycle-slip list (the online pass's).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

#: The filter's per-run bookkeeping (arrays whose first axis is the run), kept in a checkpoint and
#: taken for the replayed run from a replay.
_PER_RUN = ("rejected", "clock_jumps", "range_jumps", "_ref_epoch", "_ref_val", "_pend", "_pend_epoch",
            "range_jump_stat", "_baro_ref_k", "_baro_ref", "_baro_pend_k", "_baro_pend_d", "baro_jumps",
            "baro_jump_stat", "_antenna_fed_back_e", "_slip_major_k", "_slip_pend_k", "_slip_pend", "rbias_sigma2")
#: The bookkeeping shared by the runs (their channels are the same), or set anew at each epoch:
#: put back as it was after a replay.
_SHARED = ("prev_ids", "sat_seen", "_taken")


@dataclass
class _Loop:
    """The EKF loop's state: navigation, error state and covariance, the last IMU sample
    integrated and the sub-step cache of the interval (``_Filter._event``)."""

    nav: object
    x: np.ndarray
    P: np.ndarray
    i_prev: int = 0
    sub: object = None

    def copy(self):
        return _Loop(self.nav, self.x.copy(), self.P.copy(), self.i_prev, self.sub)


def _copied(v):
    if isinstance(v, np.ndarray):
        return v.copy()
    if isinstance(v, dict):
        return {k: _copied(u) for k, u in v.items()}
    return v


class Replay:
    """Checkpoints and the replay of one run (a mixin of the filter)."""

    def _bookkeeping(self):
        return {name: _copied(getattr(self, name)) for name in (*_PER_RUN, *_SHARED, "rejected_kind", "_slip_prev")}

    def _restore(self, book):
        for name, v in book.items():
            setattr(self, name, _copied(v))

    def _checkpoint(self, n, k, st):
        """The state after GNSS epoch k (event ``n`` of the loop); those older than the watch's
        reach (``ImuWatch.reach``) are dropped."""
        self._checkpoints[k] = (n, st.copy(), self._bookkeeping())
        for old in [e for e in self._checkpoints if e < k - self.watch.reach]:
            del self._checkpoints[old]

    def replay(self, r, a, n_now, st, freed):
        """Process run r's events after GNSS epoch a through event ``n_now`` again, from
        checkpoint a, with ``freed`` {GNSS epoch: (n, n) covariance added to run r's before that
        epoch's updates}; run r's state in ``st`` and its bookkeeping take the result. Returns
        False (nothing done) when checkpoint a is gone."""
        if a not in self._checkpoints:
            return False
        n_a, st_a, book_a = self._checkpoints[a]
        live = self._bookkeeping()
        n_innov, n_slips = len(self.innov), len(self.slips)
        watch, self.watch = self.watch, None  # the watch's chains follow the live pass only
        self._restore(book_a)
        add = {}
        for e, q in freed.items():
            add[e] = np.zeros((self.R, self.L.n, self.L.n))
            add[e][r] = q
        self._freed = add
        again = st_a.copy()
        try:
            for i in self._order[n_a + 1 : n_now + 1]:
                self._event(again, i)
        finally:
            self._freed, self.watch = None, watch
        got = self._bookkeeping()
        self._restore(live)
        del self.innov[n_innov:]
        del self.slips[n_slips:]
        for name in _PER_RUN:
            getattr(self, name)[r] = got[name][r]
        for kind in {**self.rejected_kind, **got["rejected_kind"]}:  # a kind either pass counted
            mine = np.broadcast_to(np.asarray(self.rejected_kind.get(kind, 0)), (self.R,)).copy()
            mine[r] = np.broadcast_to(np.asarray(got["rejected_kind"].get(kind, 0)), (self.R,))[r]
            self.rejected_kind[kind] = mine
        if self._slip_prev is not None and got["_slip_prev"] is not None and got["_slip_prev"][0] == self._slip_prev[0]:
            prev = list(self._slip_prev)
            for j in (2, 3, 4):  # the per-run parts: SD phases, the antenna, the feedback sum
                if prev[j] is not None:
                    prev[j] = prev[j].copy()
                    prev[j][r] = got["_slip_prev"][j][r]
            self._slip_prev = tuple(prev)
        fields = {}
        for name in ("r_e", "v_e", "C_eb", "dtheta_prev_b", "dv_prev_b"):
            fields[name] = getattr(st.nav, name).copy()
            fields[name][r] = getattr(again.nav, name)[r]
        st.nav = replace(st.nav, **fields)
        st.x = st.x.copy()
        st.x[r] = again.x[r]
        st.P = st.P.copy()
        st.P[r] = again.P[r]
        return True
