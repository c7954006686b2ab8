"""Probe (issue 20): the graph's IMU compensation sample by sample in compiled code (numba).

Pre-registered: this protocol was committed before its runs. Why (2026-12-22, sgps 1,200 s, seed
6000, one BLAS thread, the where-the-time-goes profile of ``benchmarks.goals``): the online
estimators' builder compensates each interval's 100 IMU samples at the guess
(``ImuRows._compensate``) with some forty numpy calls on (100, 3) arrays: 0.43 ms an interval
unprofiled (measured on a 300 s mission), 16.5 % of iSAM2's profiled time and 15 % of the
fixed-lag smoother's. The change: the per-sample part (the relative rotation within the interval,
the attitude and velocity along it, the Earth-rate and Coriolis removal, the sculling term, the
interval's sums for the manoeuvre noise) is one ``numba.njit`` kernel
(``factors.imu.compensate_samples``; a development prototype took 7.4 us an interval against the
numpy part's ~0.3 ms); the per-interval part (gravity, the down direction, the noise PSDs) stays
numpy. The same arithmetic, summed sequentially instead of by cumulative sums, and the rotation by
Rodrigues' formula instead of scipy's quaternion: the answers move by round-off, which can move
where a Gauss-Newton loop stops (``probe_online_epoch`` saw 1.2e-5 m on the sgps batch's target).
It adds numba (and llvmlite) to the runtime dependencies; the kernel is cached on disk after its
first compile, and its load (about 0.4 s, measured on the prototype) falls in the first estimator
timed in each fresh process here (iSAM2), so it is counted.

Protocol:

- code: ``BASE_COMMIT`` (the session's start, 683fe8f) and the working tree, each in its own fresh
  process, alternated, REPEAT (3) repetitions per receiver; missions: ``benchmarks.bench_graph``'s,
  seed 6000, sgps and cpgps, 1,200 s; the kernel compiled once before the first timed process (a
  user's first run compiles it: that time is reported in the notes of this file, not in the ratios);
- figures: iSAM2's online time (``smoothed=False``) with its median and p99 epoch, the fixed-lag
  smoother's total, the batch smoother's total (from the EKF); medians and the median of the
  per-repetition ratio (new over base); the answers' largest differences;
- decision rule: the change stays if iSAM2's ratio and the fixed-lag smoother's are below 0.95 on
  both receivers and the batch's below 1.02 on both, every position and target difference is below
  1e-4 m (round-off and where a loop stops; a tenth of a millimetre, ten times below the issue's
  1 mm) and the position sigmas within 1e-5 relative; otherwise it is reverted (and numba with it).
  Reported either way.

Outcome (2026-12-22, 262 s on 2 cores; ``benchmarks/results/probe-compiled-compensation.json``):
the rule failed and the change was reverted (it is commit 6370f26; numba left the dependencies
with it). Ratios new over base: iSAM2 online sgps 1.007 (4.50 -> 4.89 s), cpgps 0.960; fixed-lag
sgps 1.005, cpgps 0.960; batch sgps 0.971, cpgps 1.005. The median epoch fell where the
compensation is (fixed-lag sgps 2.73 -> 2.49 ms, cpgps 3.70 -> 3.37; iSAM2 cpgps 3.84 -> 3.49),
but not by enough: ``_compensate`` took 0.44 -> 0.18 ms an interval (the kernel itself 7 us; the
rest is the per-interval numpy: gravity, geodetic, the noise PSDs), about 0.3 s of a 1,200 s mission, and
the kernel's load from numba's cache, 0.23-0.38 s in each fresh process (measured), falls in the
first estimator. The answers agreed to 1.7e-8 m (targets 3.8e-7 m). Compiled per-epoch work pays
only where most of an epoch's Python goes into it at once, not one function of 0.4 ms.

``python -m benchmarks.probe_compiled_compensation`` writes
``benchmarks/results/probe-compiled-compensation.json``.
"""

from __future__ import annotations

from benchmarks.probe_ambiguity_spans import decide

BASE_COMMIT = "683fe8f"
LIMITS = {"isam2": 0.95, "fixed-lag": 0.95, "batch": 1.02}  # the seed, mission and repetitions: probe_ambiguity_spans's


def run(quick=False):
    return decide("probe-compiled-compensation", __doc__, LIMITS, BASE_COMMIT, sigma_rel_limit=1e-5, quick=quick,
                  receivers=("sgps", "cpgps"), position_limit_m=1e-4)


if __name__ == "__main__":
    print(run().read_text())
