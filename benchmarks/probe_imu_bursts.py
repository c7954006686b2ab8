"""Probe (trust; beside issue 20's ledger): the IMU spike repair extended to bursts.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was committed beyond a development prototype (BASE_COMMIT is the protocol's parent). Why: a burst
of corrupt increments (ten accelerometer increments +0.5 m/s, 50 m/s^2 for 100 ms: the gross-error
probe's ``IMU burst +0.5 m/s x10``) moves the 9-sample median with it, so ``imu_spikes`` leaves it
to the screens behind: the batch's IMU screen and the online IMU watch catch it, the EKF's
majority rule widens its prediction and stays 6-8 m off with metre sigmas, and ``ekf-paper`` on
sgps sees nothing (68.7 m RMS against 7.45 clean, target 107 m; ``probe_ekf_fault_inflation``).
Yet such a burst is plain in the IMU's own stream: it starts with a jump between adjacent samples
that no airframe makes (beyond the spike test's floors, 4 g or 1 rad/s in 10 ms) and ends with one
back. ``imu_spikes._bursts``: a jump beyond the threshold, then one of the opposite sign within
``BURST_MAX_SAMPLES`` (100) whose sum with it is within ``BURST_EDGE_AGREEMENT`` (0.25) of its
size, 5 or more samples later (shorter ones are the median's); the samples between lose the two
jumps' mean. Development look (tuning seed 1001, the gross-error probe's mission): the burst's ten
samples found on every receiver and repaired to 2.4e-5 m/s of the clean increments (1.2 noise
sigmas); every estimator at its clean answer (EKF sgps 2.895 against 2.896 m, ``ekf-paper`` 8.548
against 8.549, batch 2.905 / 2.906, iSAM2 2.869 / 2.870; targets within 0.02 m).

- code: the working tree; "without" is the same code with ``imu_spikes._bursts`` finding nothing
  (today's repair), in one process;
- seeds: 7481-7500 (not used before), none of the tuning seeds;
- A, clean missions: the U-2 scenario (whole, 3,700 s), ``fighter_targeting`` and
  ``fighter_turns`` (the most manoeuvring stream), seeds 7481-7500 (60 missions, sgps: the IMU
  stream is the receiver's whatever it is): samples repaired by ``imu_spikes.repaired``, and the
  largest adjacent jump of specific force and body rate over its threshold;
- B, bursts written into the clean streams of ``fighter_turns`` (seeds 7481-7485): per stream,
  lengths 5, 10, 30 and 100 samples, on each accelerometer axis at 5 g and 20 g and each gyro axis
  at 1.5 and 5 rad/s, both signs, at positions drawn from ``numpy.random.default_rng(seed)`` at
  least 300 samples apart (one burst per repair call): found if the masked samples are exactly
  the burst's, and the repaired increments' largest error against the clean stream in noise
  sigmas per sample; and, to show the design's edges (reported, and expected unrepaired): 3.5 g
  and 0.8 rad/s (under the floors), 150 samples (over ``BURST_MAX_SAMPLES``), a burst whose end
  jump is half its start's;
- C, estimators: the gross-error probe's mission (U-2 600 s, SAR thinned by 5), each receiver,
  seeds 7481-7483; the clean mission, the accelerometer burst (``IMU burst +0.5 m/s x10`` at
  epoch 300) and a gyro burst (ten increments +0.015 rad on the x axis, 1.5 rad/s for 100 ms, at
  the same epoch), with and without the burst repair: EKF, ``ekf-paper``, the batch smoother
  (from the EKF) and iSAM2 online: RMS 3-D position and final 3-D target error;
- D, the probe's other corrupt-record cases (``CASES`` but clean, ``SAR_CASES``,
  ``PREDICTION_CASES`` but the burst) on seed 7481, each receiver: the samples the repair masks
  with and without ``_bursts`` (expected the same: none is a burst);
- decision rule: the burst repair stays if all hold: A, no sample repaired on any clean mission;
  B, every burst of 5-100 samples at or over the floors found exactly with its largest error at
  most 5 noise sigmas, and none of the edge cases repaired; C, with the repair every estimator's
  RMS and target error on each burst mission within 1.02 times its clean figure plus 0.02 m; D,
  the same samples masked in every other case. Otherwise it is reverted. Reported either way.

Outcome (2026-12-24, 7.9 min, calibration 44.3 / 27.0 / 14.7 ms; commit 4b43303;
``benchmarks/results/probe-imu-bursts.json``): **the rule was missed on B; the change was
reverted (57d2ccc).** A passed (no sample repaired on the 60 clean missions; the largest adjacent
jump 1.1 % of its threshold, fighter_turns' gyro), C passed (with the repair every estimator
within 1.02x + 0.02 m of clean on both bursts, every receiver and seed; without it the
accelerometer burst gave ``ekf-paper`` sgps 63-68 m RMS, target 118-121 m, and the gyro burst
gave iSAM2 online 98-329 m RMS, the EKF cpgps 49-55 m, ``ekf-paper`` sgps 76-80 m), D passed
(the other cases' masks unchanged). B: all 480 bursts found exactly and every edge case left
alone, but three 5 rad/s gyro bursts were repaired with errors of 12, 22 and 57 noise sigmas
(limit 5; 5, 10 and 100 samples long): the offset taken from the two edge jumps carries the
airframe's own body-rate change across each edge sample, which in fighter_turns' rolls is many
gyro noise sigmas (tiny in attitude: tens of microradians), and the tuning seeds' 192 bursts had
not met one (worst 3.1 sigmas). The probe runs on 4b43303 (``imu_spikes._bursts`` is not in
the tree after the revert).

``python -m benchmarks.probe_imu_bursts`` writes ``benchmarks/results/probe-imu-bursts.json``.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write

BASE_COMMIT = "aeaa904"
SEEDS = tuple(range(7481, 7501))
RECEIVERS = ("sgps", "dgps", "cpgps")
G0 = 9.80665
LENGTHS = (5, 10, 30, 100)
ACCEL_G, GYRO_RPS = (5.0, 20.0), (1.5, 5.0)
#: (label, sensor, size in g or rad/s, length, end jump's fraction of the start's)
EDGE_CASES = (("accel 3.5 g", "accel", 3.5, 10, 1.0), ("gyro 0.8 rad/s", "gyro", 0.8, 10, 1.0),
              ("accel 5 g x150", "accel", 5.0, 150, 1.0), ("accel 5 g, half back", "accel", 5.0, 10, 0.5))
ROOT = Path(__file__).resolve().parents[1]


class _Without:
    """``imu_spikes._bursts`` finding nothing while in use (today's repair)."""

    def __enter__(self):
        from fgsar.models import imu_spikes

        self.mod, self.base = imu_spikes, imu_spikes._bursts
        imu_spikes._bursts = lambda rate, limit, start=0: (np.zeros(0, int), np.zeros(0, int), np.zeros(0))

    def __exit__(self, *exc):
        self.mod._bursts = self.base


def _jump_over_threshold(imu, spec):
    from fgsar.models import imu_spikes

    dt = np.diff(imu.time_s)
    w_lim, f_lim = imu_spikes.thresholds(spec, float(np.median(dt)))
    w = np.abs(np.diff(imu.dtheta_b_rad / dt[:, None], axis=0)).max() / w_lim
    f = np.abs(np.diff(imu.dv_b_mps / dt[:, None], axis=0)).max() / f_lim
    return float(w), float(f)


def _burst_case(imu, spec, sensor, axis, size, length, back, at):
    """Write one burst into copies of ``imu``'s increments and repair; (found exactly, largest
    error in noise sigmas per sample, samples masked)."""
    from fgsar.models import imu_spikes

    dt = np.diff(imu.time_s)
    step = float(np.median(dt))
    dth, dv = imu.dtheta_b_rad.copy(), imu.dv_b_mps.copy()
    inc, sigma = ((dv, spec.accel_vrw_mps_per_rts * np.sqrt(step)) if sensor == "accel"
                  else (dth, spec.gyro_arw_rad_per_rts * np.sqrt(step)))
    rate = size * (G0 if sensor == "accel" else 1.0)
    inc[at : at + length, axis] += rate * dt[at : at + length]
    if back != 1.0:  # the end jump a fraction of the start's: the stream stays off after it
        inc[at + length :, axis] += (1.0 - back) * rate * dt[at + length :]
    a, b, mask = imu_spikes.repaired(imu.time_s, dth, dv, spec)
    want = np.zeros(mask.size, bool)
    want[at : at + length] = True
    got = b if sensor == "accel" else a
    clean = imu.dv_b_mps if sensor == "accel" else imu.dtheta_b_rad
    err = float(np.abs(got[at : at + length, axis] - clean[at : at + length, axis]).max() / sigma)
    return bool(np.array_equal(mask, want)), err, int(mask.sum())


def _rms_target(est, truth):
    from analysis.metrics import run_errors

    r = run_errors(est, truth)
    return float(np.sqrt(np.mean(np.sum(r.position_n_m**2, axis=1)))), float(np.linalg.norm(r.target_n_m[-1, 0]))


def _estimators(m):
    from fgsar.estimators import ekf, graph

    e = ekf.run(m)
    return {"ekf": e, "ekf-paper": ekf.run(m, ekf.paper_options(m.receiver)), "batch": graph.batch(m, init=e),
            "isam2": graph.isam2(m, smoothed=False)[0]}


def run(quick=False, seeds=SEEDS, name="probe-imu-bursts", doc=__doc__, base_commit=BASE_COMMIT):
    """The protocol on ``seeds`` (A: all, B: the first five, C: the first three, D: the first),
    written to ``benchmarks/results/<name>.json`` with ``doc``'s protocol as its notes."""
    from benchmarks.probe_gross_errors import CASES, PREDICTION_CASES, SAR_CASES, corrupt
    from fgsar.models import imu_spikes
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    t_start = time.perf_counter()
    cases = []
    b_seeds, c_seeds, d_seed = seeds[:5], seeds[:3], seeds[0]
    seeds = seeds[:2] if quick else seeds
    # A: clean missions
    a_ok = True
    for scen_name in ("u2_racetrack", "fighter_targeting", "fighter_turns"):
        scen = load_scenario(ROOT / "scenarios" / f"{scen_name}.toml")
        repaired, jumps = 0, []
        for seed in seeds:
            m, _, _ = simulate(scen, "sgps", seed)
            _, _, mask = imu_spikes.repaired(m.imu.time_s, m.imu.dtheta_b_rad, m.imu.dv_b_mps, m.spec)
            repaired += int(mask.sum())
            jumps.append(_jump_over_threshold(m.imu, m.spec))
        a_ok &= repaired == 0
        cases.append({"case": f"A clean {scen_name}", "missions": len(seeds), "samples_repaired": repaired,
                      "largest_gyro_jump_over_threshold": max(j[0] for j in jumps),
                      "largest_accel_jump_over_threshold": max(j[1] for j in jumps), "pass": repaired == 0})
    # B: bursts written into clean fighter_turns streams
    b_ok = True
    scen = load_scenario(ROOT / "scenarios" / "fighter_turns.toml")
    found = total = 0
    worst = 0.0
    for seed in b_seeds[:1] if quick else b_seeds:
        m, _, _ = simulate(scen, "sgps", seed)
        rng = np.random.default_rng(seed)
        n = m.imu.dv_b_mps.shape[0]
        for sensor, sizes in (("accel", ACCEL_G), ("gyro", GYRO_RPS)):
            for size in sizes:
                for length in LENGTHS:
                    for axis in range(3):
                        for sign in (1.0, -1.0):
                            at = int(rng.integers(300, n - 300))
                            ok, err, _ = _burst_case(m.imu, m.spec, sensor, axis, sign * size, length, 1.0, at)
                            total += 1
                            found += ok
                            worst = max(worst, err) if ok else worst
                            b_ok &= ok and err <= 5.0
                            if not ok or err > 5.0:
                                cases.append({"case": f"B miss seed {seed} {sensor} {sign * size:g} x{length} axis {axis}",
                                              "at": at, "error_sigmas": err})
        for label, sensor, size, length, back in EDGE_CASES:
            at = int(rng.integers(300, n - 300))
            _, err, masked = _burst_case(m.imu, m.spec, sensor, 0, size, length, back, at)
            b_ok &= masked == 0
            cases.append({"case": f"B edge {label} seed {seed}", "samples_repaired": masked, "pass": masked == 0})
    cases.append({"case": "B bursts", "bursts": total, "found_exactly": found, "largest_error_sigmas": worst,
                  "pass": bool(b_ok)})
    # C: estimators on the gross-error probe's mission
    c_ok = True
    scen = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").sar_thinned(5).truncated(600.0)

    def gyro_burst(mission, k=300):
        g = copy.deepcopy(mission)
        i = int(np.searchsorted(g.imu.time_s, g.gnss.time_s[k]))
        g.imu.dtheta_b_rad[i : i + 10, 0] += 0.015
        return g

    for rx in RECEIVERS:
        for seed in c_seeds[:1] if quick else c_seeds:
            clean, truth, _ = simulate(scen, rx, seed)
            ref = {k: _rms_target(e, truth) for k, e in _estimators(clean).items()}
            for label, bad in (("accel burst", corrupt(clean, "IMU burst +0.5 m/s x10")), ("gyro burst", gyro_burst(clean))):
                got = {k: _rms_target(e, truth) for k, e in _estimators(bad).items()}
                with _Without():
                    without = {k: _rms_target(e, truth) for k, e in _estimators(bad).items()}
                row = {"case": f"C {label} {rx} seed {seed}"}
                for k in ref:
                    ok = all(g <= 1.02 * c + 0.02 for g, c in zip(got[k], ref[k]))
                    c_ok &= ok
                    row[k] = {"clean_rms_target_m": [round(x, 3) for x in ref[k]],
                              "repaired_rms_target_m": [round(x, 3) for x in got[k]],
                              "without_rms_target_m": [round(x, 3) for x in without[k]], "pass": bool(ok)}
                cases.append(row)
    # D: the other corrupt-record cases
    d_ok = True
    others = CASES[1:] + SAR_CASES + tuple(k for k in PREDICTION_CASES if k != "IMU burst +0.5 m/s x10")
    for rx in RECEIVERS:
        clean, _, _ = simulate(scen, rx, d_seed)
        for kind in others:
            bad = corrupt(clean, kind)
            _, _, m_new = imu_spikes.repaired(bad.imu.time_s, bad.imu.dtheta_b_rad, bad.imu.dv_b_mps, bad.spec)
            with _Without():
                _, _, m_old = imu_spikes.repaired(bad.imu.time_s, bad.imu.dtheta_b_rad, bad.imu.dv_b_mps, bad.spec)
            same = bool(np.array_equal(m_new, m_old))
            d_ok &= same
            cases.append({"case": f"D {kind} {rx}", "masked": int(m_new.sum()), "masked_without": int(m_old.sum()),
                          "pass": same})
    seconds = time.perf_counter() - t_start
    keep = a_ok and b_ok and c_ok and d_ok
    cases.append({"case": "decision", "median_s": seconds, "a_pass": bool(a_ok), "b_pass": bool(b_ok),
                  "c_pass": bool(c_ok), "d_pass": bool(d_ok), "burst_repair_kept": bool(keep),
                  "base_commit": base_commit})
    return write(name, cases, doc.split("Pre-registered: ")[1].split("``python -m")[0].strip())


if __name__ == "__main__":
    print(run().read_text()[-3000:])
