"""Development look (issue 18, 2026-12-20; not a decision, not pre-registered): where the dgps
target's extra variance comes from.

On the evaluation seeds every dgps estimator's target covariance after set 2 is 1.2-1.6 times its
squared error on every axis while the aircraft's sigmas hold (``docs/sar.md``, "The dgps target
NEES"). Here the truth is simulated without one error source at a time and the full-order EKF
runs as shipped (the Mission's ``spec``, what the filter assumes, is the shipped scenario's), so
the drop of the mean squared target error shows that source's share of the real error, against
the same filter covariance. Seeds 1-40 (40 runs a variant; the same draws of every other error
in each variant, so the variants are paired), ``scenarios/u2_racetrack.toml`` cut at 700 s.
Variants (a source "off": its sigmas scaled by ``OFF_SCALE``, 0.1): ``default``; ``sar-off`` (SAR
noise and biases); ``slow-off`` (ionosphere, its gradient and the troposphere); ``imu-off`` (IMU
biases, scale factors and misalignments; the random walks kept); ``code-off`` (rover and station code noise); cpgps ``default`` and
``sar-off`` beside; ``code-white``: the rover's code noise white at the sigma the filters assume
for it (``noise.white_equivalent_sigma``, 1.15 m for 1.0 m and 0.5 s at 1 Hz) instead of the
0.5 s Gauss-Markov loop, so the truth's code noise is exactly the filters' model. Each "off"
variant is run twice: the filter assuming the shipped models, so the source's share of the real
target error (through the filter's fixed gains: the shares add) is the drop of the mean squared
error from ``default`` over the default's mean variance; and, as ``<variant> known``, the filter
told of it too (its spec from the same truth scenario), whose ratio says whether the filter is
consistent without that source. (The drop of the filter's variance when told is no share: told,
the filter weighs everything else anew.) With 40 runs each ratio has a sampling sigma of about
0.22 (chi-square(1)), differences between paired variants less. Outcome in ``docs/sar.md``.

``python -m benchmarks.dev_dgps_target_split`` writes ``benchmarks/results/dev-dgps-target-split.json``.

Outcome (run of 2026-12-22 on 93de81e, 855 s on 2 cores): the white code noise changes nothing
(dgps N / E / D 0.816 / 0.914 / 0.877 against the default's 0.814 / 0.916 / 0.878), so the
filters' white-equivalent code model is not the cause; no source removed from truth and filter
brings the ratio beyond its sampling (``known``: 0.69-1.01); the default's own ratio on these
seeds is within about one sampling sigma of 1. The cause of the evaluation seeds' 0.63-0.81 is
not found here (``docs/sar.md``).
"""

from __future__ import annotations

import dataclasses
import time
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from benchmarks.harness import write

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "u2_racetrack.toml"
DURATION_S = 700.0
SEEDS = tuple(range(1, 41))
VARIANTS = {"dgps": ("default", "sar-off", "slow-off", "imu-off", "code-off", "code-white"),
            "cpgps": ("default", "sar-off")}
#: What "off" does to a source's sigmas: scales them by this (a CHOICE: 0.1 leaves 1 % of its
#: variance; with 1e-9 the filter told of it diverged, its covariance no longer positive definite).
OFF_SCALE = 0.1
_SPEC = {}  # receiver -> the shipped scenario's SensorSpec (a worker's cache)


def _scaled(obj, names):
    return dataclasses.replace(obj, **{n: getattr(obj, n) * OFF_SCALE for n in names})


def _truth_scenario(sc, variant):
    """``sc`` with the variant's error source scaled by ``OFF_SCALE``."""
    if variant == "sar-off":
        er = _scaled(sc.sar.errors, ("range_clock_sigma_m", "propagation_speed_sigma", "doppler_sigma_mps",
                                     "frequency_sigma", "range_noise_sigma_m", "range_rate_noise_sigma_mps"))
        return dataclasses.replace(sc, sar=dataclasses.replace(sc.sar, errors=er))
    if variant in ("slow-off", "code-off"):
        names = (("iono_gradient_sigma", "tropo_zenith_sigma_m", "iono_zenith_sigma_m") if variant == "slow-off"
                 else ("code_loop_sigma_m", "base_code_sigma_m"))
        return dataclasses.replace(sc, gps=dataclasses.replace(sc.gps, errors=_scaled(sc.gps.errors, names)))
    if variant == "code-white":
        from fgsar.models.noise import white_equivalent_sigma

        ge, rate = sc.gps.errors, sc.gps.rate_hz
        white = white_equivalent_sigma(ge.code_loop_sigma_m, ge.code_loop_tau_s, 1.0 / rate)
        return dataclasses.replace(sc, gps=dataclasses.replace(sc.gps, errors=dataclasses.replace(
            ge, code_loop_sigma_m=white, code_loop_tau_s=1e-6)))
    if variant == "imu-off":
        return dataclasses.replace(sc, imu=_scaled(sc.imu, (
            "gyro_turn_on_sigma_rps", "gyro_gm_sigma_rps", "gyro_scale_factor_sigma", "gyro_misalignment_sigma_rad",
            "accel_turn_on_sigma_mps2", "accel_gm_sigma_mps2", "accel_scale_factor_sigma", "accel_misalignment_sigma_rad")))
    return sc


def _one(args):
    """One run: (receiver, variant, seed, target error (3,) NED after set 2, its covariance)."""
    receiver, variant, seed = args
    known = variant.endswith(" known")
    variant = variant.removesuffix(" known")
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    from analysis.metrics import run_errors
    from fgsar.estimators import estimate
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    sc = load_scenario(SCENARIO).truncated(DURATION_S)
    m, tr, _ = simulate(_truth_scenario(sc, variant), receiver, seed)
    if variant != "default" and not known:
        if receiver not in _SPEC:
            _SPEC[receiver] = simulate(sc, receiver, seed)[0].spec
        m = dataclasses.replace(m, spec=_SPEC[receiver])
    (e,) = estimate(m, "ekf")
    r = run_errors(e, tr)
    last = sc.sar.looks[-1]
    k = int(np.searchsorted(r.time_s, last.time_s + (last.count - 1) * last.interval_s))
    return receiver, variant + (" known" if known else ""), seed, r.target_n_m[k, 0], r.target_cov_n_m2[k, 0]


def run():
    t0 = time.perf_counter()
    variants = {rx: vs + tuple(f"{v} known" for v in vs if v.endswith("-off")) for rx, vs in VARIANTS.items()}
    tasks = [(rx, v, s) for rx, vs in variants.items() for v in vs for s in SEEDS]
    with get_context("spawn").Pool(2) as pool:
        res = pool.map(_one, tasks, chunksize=4)
    cases = []
    for rx, vs in variants.items():
        for v in vs:
            te = np.stack([e for x, vv, _, e, _ in res if (x, vv) == (rx, v)])
            var = np.stack([np.diag(c) for x, vv, _, _, c in res if (x, vv) == (rx, v)])
            cases.append({"case": f"{rx} {v}", "median_s": float("nan"), "min_s": float("nan"), "max_s": float("nan"),
                          "runs": int(te.shape[0]),
                          "target_sq_over_var_ned": np.round(np.mean(te**2, axis=0) / np.mean(var, axis=0), 3).tolist(),
                          "target_rms_ned_m": np.round(np.sqrt(np.mean(te**2, axis=0)), 3).tolist(),
                          "target_sigma_ned_m": np.round(np.sqrt(np.mean(var, axis=0)), 3).tolist()})
    for rx, vs in VARIANTS.items():  # each source's share of the real target error, per axis
        fig = {c["case"]: c for c in cases}
        base = fig[f"{rx} default"]
        ms0, var0 = np.square(base["target_rms_ned_m"]), np.square(base["target_sigma_ned_m"])
        for v in [v for v in vs if v.endswith("-off")]:
            truth = (ms0 - np.square(fig[f"{rx} {v}"]["target_rms_ned_m"])) / var0
            cases.append({"case": f"{rx} {v}: share of the real target error", "median_s": float("nan"),
                          "min_s": float("nan"), "max_s": float("nan"), "share_ned": np.round(truth, 3).tolist()})
    seconds = time.perf_counter() - t0
    cases.append({"case": "all", "median_s": seconds, "min_s": seconds, "max_s": seconds})
    return write("dev-dgps-target-split", cases, __doc__.split("\n\n")[1].strip())


if __name__ == "__main__":
    print(run().read_text())
