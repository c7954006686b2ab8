"""Development look (issue 20, 2026-12-24; not a decision, not pre-registered): why GTSAM's
Cholesky elimination refuses fgsar's graphs, and whether a change of units would let it.

The design notes said the clock variables, which GTSAM's pseudorange factor holds in seconds
(Jacobians of 3e8 beside metres), made Cholesky report an indeterminate system; issue 20 calls
that a parameterisation problem to solve. This look tests the claim on the batch smoother's own
graph (``benchmarks.bench_graph``'s missions, seed 6000, 1,200 s, sgps and cpgps, linearized at the
EKF's trajectory: the batch's first Gauss-Newton step) and on a two-variable chain:

- ``two_variable_chain``: ``x1`` with a prior of 1 m and ``x1 - x2`` known to ``s`` (a stiff
  link, as the inertial chain's relative positions): whether GTSAM's multifrontal and sequential
  Cholesky eliminate it, with the equilibrated condition number of its information matrix;
- ``multifrontal``: GTSAM's multifrontal Cholesky (``eliminateMultifrontal`` without a function:
  ``EliminatePreferCholesky``) on the graph as built, and again with every variable held in
  seconds (clock ``c``, clock drift ``d``, baro error ``h``) rescaled to metres (their Jacobian
  columns divided by c): the variable GTSAM names, and the equilibrated condition number of the
  information of that variable's clique (from the QR tree's square root: ``cond(R D^-1)^2``,
  ``D`` its column norms), against GTSAM's limit (the LLT's reciprocal condition estimate below
  ``sqrt(eps)`` = 1.5e-8 is refused, whatever the units);
- ``sequential``: GTSAM's sequential Cholesky and QR (one variable a step, so each frontal block
  is one variable's) against the multifrontal QR the batch uses, REPEAT alternated repetitions
  in one process: times and the largest difference of the step (poses' positions, targets);
- ``time_major_ordering`` (added after the first run, the same day): the multifrontal QR and
  Cholesky with the variables ordered by time instead of COLAMD, against COLAMD's QR step;
- ``isam2``: iSAM2 (online, ``smoothed=False``) with ``setFactorization("CHOLESKY")`` on sgps.

Outcome (2026-12-24, 2 cores; first run f40d9b0, rerun with the time-major case 1465955: every
figure but the times equal to the digit, the times of the rerun 8-10 % longer; the JSON is the rerun's; ``benchmarks/results/dev-cholesky.json``): the units are not
the cause. GTSAM 4.3.0 refuses a frontal block whose information, equilibrated, has a condition
number above about 6.7e7 (1 / sqrt(eps)): the two-variable chain eliminates at a link of 1 mm
(condition 4e6) and is refused at 0.1 mm (4e8), by the multifrontal Cholesky; the sequential one
(one variable a frontal block) takes every link down to 1 um. On the batch's graph the multifrontal
Cholesky stops at the root clique (sgps: 123 frontal dimensions, equilibrated condition 2.0e11,
named variable r22467; cpgps: 157, 5.3e9, x610), and with the clock, clock drift and baro error in
metres it stops at the same variable with the same condition (the diagonal of its square root
then spans 0.32 to 5.2e7 instead of 0.32 to 3.4e9): the stiff inertial chain's conditioning, which
no change of units moves. The sequential Cholesky eliminates sgps in 0.126 s against 0.284 s for the
multifrontal QR (medians of 3), the step 4.1e-5 m off QR's (its largest move 4.8 m); on cpgps it is
refused too (at an ambiguity span variable, arc 5's sixth, where the 0.2 um ties between an arc's
span variables sit; likely a pivot lost to rounding, not separated further), and it gives a Bayes net, not the tree the covariance sweep reads. iSAM2 set to
Cholesky is refused at its second pose (x1). With the variables ordered by time, the multifrontal
Cholesky passes sgps (0.124 s against COLAMD's QR 0.306 s and the time-major QR 0.227 s on the rerun;
the step 3.4e-5 m off) and is refused on cpgps (at w1199, the root, where the arcs' ambiguities
gather); a time-major tree also puts every epoch on the root's path (9,619 cliques, all visited by
the covariance sweep where COLAMD's needs 1,473), which a development run measured at 0.35 s
against 0.065 s for a sparse set of keys. So Cholesky could replace at most the first of the sgps /
dgps batch's two QR eliminations, about 0.16 s of a 3 s run: not pursued.

``python -m benchmarks.dev_cholesky`` writes ``benchmarks/results/dev-cholesky.json``.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.harness import write

SEED, DURATION_S, REPEAT = 6000, 1200.0, 3
SECONDS_VARIABLES = "cdh"  # the graph's variables held in seconds (clock, clock drift, baro error)


def _named(err):
    """The variable GTSAM names, else the error's first line."""
    from fgsar.estimators.graph.solve import symbol_named

    return symbol_named(err) or (str(err).splitlines()[0][:120] if str(err) else "?")


def _equilibrated_condition(R):
    """Condition number of ``R' R`` after symmetric diagonal equilibration (``cond(R D^-1)^2``)."""
    d = np.linalg.norm(R, axis=0)
    sv = np.linalg.svd(R / d[None, :], compute_uv=False)
    return float((sv.max() / sv.min()) ** 2)


def two_variable_chain():
    import gtsam

    unit = gtsam.noiseModel.Unit.Create(1)
    out = []
    for s in (1e-2, 1e-3, 1e-4, 1e-5, 1e-6):
        g = gtsam.GaussianFactorGraph()
        g.add(gtsam.JacobianFactor(1, np.array([[1.0 / s]]), 2, np.array([[-1.0 / s]]), np.zeros(1), unit))
        g.add(gtsam.JacobianFactor(1, np.array([[1.0]]), np.array([1.0]), unit))
        o = gtsam.Ordering()
        o.push_back(1)
        o.push_back(2)
        row = {"link_sigma_m": s,
               "equilibrated_condition": _equilibrated_condition(np.array([[1.0 / s, -1.0 / s], [1.0, 0.0]]))}
        for name, fn in (("multifrontal_cholesky", g.eliminateMultifrontal), ("sequential_cholesky", g.eliminateSequential)):
            try:
                fn(o)
                row[name] = "ok"
            except RuntimeError:
                row[name] = "indeterminate"
        out.append(row)
    return out


def _rescaled(gfg, dims, letters):
    """The same linear system with the variables whose symbol letter is in ``letters`` in units
    c times larger (metres for seconds): their Jacobian columns divided by c."""
    import gtsam

    from factors import linear
    from fgsar.constants import C_MPS

    out = gtsam.GaussianFactorGraph()
    for i in range(gfg.size()):
        f = gfg.at(i)
        if f is None:
            continue
        keys = list(f.keys())
        if not any(chr(gtsam.Symbol(k).chr()) in letters for k in keys):
            out.add(f)
            continue
        jf = gtsam.JacobianFactor(f)
        A, b = jf.getA(), jf.getb()
        model = jf.get_model()
        if model is not None:  # whiten (the linearized factors are mostly unit already)
            A, b = model.Whiten(A), model.whiten(b)
        blocks, col = [], 0
        at = gtsam.Values()
        for k in keys:
            d = dims[k]
            blk = A[:, col:col + d].copy()
            col += d
            if chr(gtsam.Symbol(k).chr()) in letters:
                blk /= C_MPS
            blocks.append((k, blk))
            at.insert(k, np.zeros(d))
        out.add(linear.block_factor(blocks, b, at).linearize(at))
    return out


def _steps_differ(a, b, n_epochs, target_ids):
    from factors import keys as K

    pos = max(float(np.abs(a.at(K.X(k))[3:] - b.at(K.X(k))[3:]).max()) for k in range(n_epochs))
    tgt = max(float(np.abs(a.at(K.T(int(t))) - b.at(K.T(int(t)))).max()) for t in target_ids)
    return pos, tgt


def _time_major(gfg, colamd):
    """An elimination ordering by time: each variable after the last epoch its factors reach."""
    import gtsam

    from factors import keys as K

    keys = [colamd.at(i) for i in range(colamd.size())]

    def native(k):
        s = gtsam.Symbol(k)
        c, i = chr(s.chr()), s.index()
        if c in "xvcdhzw":
            return i
        if c in "rimg":  # per (epoch, channel): epoch * stride + channel
            return i // K._CHANNEL_STRIDE
        return None

    nat = {k: native(k) for k in keys}
    when = {}
    for i in range(gfg.size()):
        f = gfg.at(i)
        if f is None:
            continue
        ks = list(f.keys())
        epochs = [nat[k] for k in ks if nat.get(k) is not None]
        t = max(epochs) if epochs else 0
        for k in ks:
            when[k] = max(when.get(k, -1), t)
    order = gtsam.Ordering()
    for k in sorted(keys, key=lambda k: (when.get(k, 0), nat[k] is None, nat[k] or 0, k)):
        order.push_back(k)
    return order


def graph_case(receiver):
    import gtsam

    from benchmarks.bench_graph import _scenario
    from factors import keys as K
    from fgsar.estimators import ekf
    from fgsar.estimators.graph.builder import build
    from fgsar.estimators.graph.options import GraphOptions
    from fgsar.simulation.simulate import simulate

    m, _, _ = simulate(_scenario(DURATION_S), receiver, SEED)
    mg = build(m, ekf.run(m), GraphOptions())
    gfg = mg.graph.linearize(mg.initial)
    ordering = gtsam.Ordering.ColamdGaussianFactorGraph(gfg)
    tree = gfg.eliminateMultifrontal(ordering, gtsam.EliminateQR)
    dq = tree.optimize()
    dims = {ordering.at(i): dq.at(ordering.at(i)).size for i in range(ordering.size())}
    case = {"receiver": receiver, "duration_s": DURATION_S, "seed": SEED, "variables": len(dims),
            "scalar_dimension": int(sum(dims.values())), "factors": int(gfg.size())}
    mf = {}
    for label, g in (("as_built", gfg), ("seconds_variables_in_metres", _rescaled(gfg, dims, SECONDS_VARIABLES))):
        row = {}
        try:
            g.eliminateMultifrontal(ordering)
            row["result"] = "ok"
        except RuntimeError as err:
            name = _named(err)
            row["result"] = "indeterminate"
            row["variable_named"] = name
            t = g.eliminateMultifrontal(ordering, gtsam.EliminateQR) if g is not gfg else tree
            key = gtsam.Symbol(name[0], int(name[1:])).key() if name[:1].isalpha() and name[1:].isdigit() else None
            if key is not None:
                cond = t[key].conditional()
                R = cond.R()
                row["clique_frontal_dimension"] = int(R.shape[0])
                row["clique_is_root"] = bool(t[key].isRoot())
                row["clique_equilibrated_condition"] = _equilibrated_condition(R)
                row["clique_diag_R_min_max"] = [float(np.abs(np.diag(R)).min()), float(np.abs(np.diag(R)).max())]
        mf[label] = row
    case["multifrontal_cholesky"] = mf
    case["gtsam_limit_equilibrated_condition"] = float(1.0 / np.sqrt(np.finfo(float).eps))
    times = {"multifrontal_qr": [], "sequential_cholesky": [], "sequential_qr": []}
    diffs = {}
    for _ in range(REPEAT):
        t0 = time.perf_counter()
        base = gfg.eliminateMultifrontal(ordering, gtsam.EliminateQR).optimize()
        times["multifrontal_qr"].append(time.perf_counter() - t0)
        for name, fn in (("sequential_cholesky", lambda: gfg.eliminateSequential(ordering)),
                         ("sequential_qr", lambda: gfg.eliminateSequential(ordering, gtsam.EliminateQR))):
            t0 = time.perf_counter()
            try:
                d = fn().optimize()
            except RuntimeError as err:
                diffs[name] = {"result": "indeterminate", "variable_named": _named(err)}
                times[name].append(None)
                continue
            times[name].append(time.perf_counter() - t0)
            pos, tgt = _steps_differ(base, d, mg.n_epochs, m.targets.target_id)
            diffs[name] = {"result": "ok", "step_position_diff_m": pos, "step_target_diff_m": tgt}
    # A time-major ordering (each variable eliminated after the last epoch of its factors; the
    # variables of no epoch, such as targets and ambiguities, after that epoch's own): every
    # frontal block then holds one epoch or so, not the root's run of poses.
    tm = _time_major(gfg, ordering)
    tm_row = {"cliques": None}
    for name, fn in (("multifrontal_qr", gtsam.EliminateQR), ("multifrontal_cholesky", None)):
        t0 = time.perf_counter()
        try:
            t = gfg.eliminateMultifrontal(tm, fn) if fn else gfg.eliminateMultifrontal(tm)
        except RuntimeError as err:
            tm_row[name] = {"result": "indeterminate", "variable_named": _named(err)}
            continue
        el = time.perf_counter() - t0
        d = t.optimize()
        pos, tgt = _steps_differ(base, d, mg.n_epochs, m.targets.target_id)
        tm_row["cliques"] = int(t.size())
        tm_row[name] = {"result": "ok", "time_s": el, "step_position_diff_m": pos, "step_target_diff_m": tgt}
    tm_row["colamd_cliques"] = int(tree.size())
    case["time_major_ordering"] = tm_row
    biggest = max(float(np.abs(base.at(K.X(k))[3:]).max()) for k in range(mg.n_epochs))
    case["step_largest_position_m"] = biggest
    case["elimination_times_s"] = {k: {"median": float(np.median([x for x in v if x is not None]))
                                       if any(x is not None for x in v) else None, "times": v}
                                   for k, v in times.items()}
    case["sequential_against_multifrontal_qr"] = diffs
    return case


def isam2_case():
    import importlib

    from benchmarks.bench_graph import _scenario
    from fgsar.errors import FgsarError
    from fgsar.estimators.graph import isam2
    from fgsar.simulation.simulate import simulate

    online = importlib.import_module("fgsar.estimators.graph.online")
    m, _, _ = simulate(_scenario(DURATION_S), "sgps", SEED)
    qr_params = online._isam2_params

    def cholesky_params(options):
        p = qr_params(options)
        p.setFactorization("CHOLESKY")
        return p

    online._isam2_params = cholesky_params
    try:
        isam2(m, smoothed=False)
        return {"receiver": "sgps", "result": "ok"}
    except FgsarError as err:
        return {"receiver": "sgps", "result": "indeterminate", "message": str(err)}
    finally:
        online._isam2_params = qr_params


def run():
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1, user_api="blas"):
        cases = {"two_variable_chain": two_variable_chain(),
                 "graphs": [graph_case(rx) for rx in ("sgps", "cpgps")],
                 "isam2_cholesky": isam2_case()}
    return write("dev-cholesky", cases, __doc__.split("``python -m")[0].strip())


if __name__ == "__main__":
    print(run())
