"""The answer first: the graph estimators against the EKFs on the same runs (issue 22).

Computed from a study's summary rows (``analysis.report.summarize``): each graph estimator's RMS
error over each EKF's, with the paired 95 % bootstrap interval of ``analysis.metrics
.paired_rms_ratio``, a word for each (better, tie, worse), the paper's figures beside ours, and
two or three sentences that say it.
"""

from __future__ import annotations

import numpy as np

from analysis.paper_tables import PAPER_AIRCRAFT, PAPER_TARGET_IMPROVEMENT_PCT

#: Paired run counts below which the verdict says its intervals are rough (a CHOICE: with fewer
#: runs a percentile bootstrap's interval is visibly too narrow).
ROUGH_BELOW_RUNS = 20

BASES = {"ekf": "the full-order EKF (with IMU-bias states)",
         "ekf-white-bias": "the EKF with the IMU biases as white noise",
         "ekf-paper": "the paper's reduced-order EKF"}
#: Our reduced-order filter's aircraft RMS over the paper's by more than this and the verdict says
#: that part of the graph's aircraft gain against it is a filter weaker than the paper's (a CHOICE:
#: 25 %, above what the sampling spread of ROUGH_BELOW_RUNS or more runs and two truth models'
#: differences account for; with fewer runs the verdict gives the figures and no judgement;
#: ``benchmarks/results/targeting-graph.json`` of 2026-12-22, 100 runs a receiver of 700 s: sgps
#: 25.5 against the paper's 17.6 ft, dgps 4.85 against 5.01, cpgps 7.71 against 3.26).
WEAKER_THAN_PAPER_RATIO = 1.25
#: The scenarios that fly the paper's mission (the U-2 racetrack and its variants), by name: only
#: on them are our filter's aircraft figures set beside the paper's (a CHOICE: the paper's figures
#: are for its racetrack; a fighter's errors against them would say nothing).
PAPER_MISSION_PREFIX = "u2_racetrack"
#: The key of a summary row under which its paired comparison with each EKF is stored.
PAIRED_KEYS = {"ekf": "paired", "ekf-white-bias": "paired_white_bias", "ekf-paper": "paired_paper"}


def is_paper_mission(scenario_name) -> bool:
    """Whether a scenario of this name flies the paper's mission (:data:`PAPER_MISSION_PREFIX`)."""
    return str(scenario_name or "").startswith(PAPER_MISSION_PREFIX)


def _word(x):
    """The verdict of a (ratio, low, high) RMS ratio against an EKF: below 1 is better."""
    if x is None:
        return "not scored"  # e.g. no SAR set inside the missions
    if not np.isfinite(x[0]) or not np.isfinite(x[1]):
        return "too few runs"
    if x[2] < 1.0:
        return "better"
    if x[1] > 1.0:
        return "worse"
    return "tie"


def verdict(rows, paper_mission):
    """The answer first: each graph estimator against each EKF on the same runs, as RMS ratios
    with paired 95 % intervals (aircraft 3-D position over the window, 3-D target after each
    SAR set), a word for each (better: the interval below 1; worse: above; tie: holds 1), and
    on the paper's mission (``paper_mission``: :func:`is_paper_mission`) the paper's figures beside
    ours and our reduced-order filter's aircraft error beside the paper's filter's (on another
    mission the paper's racetrack figures compare with nothing, and are left out). Returns
    ``(records, sentences)``; a record is a dict."""
    records = []
    for receiver, ests in rows.items():
        for name, r in ests.items():
            for base, key in PAIRED_KEYS.items():
                if key not in r:
                    continue
                p = r[key]
                final = p.get("target_set2", p.get("target_set1"))
                paper = PAPER_AIRCRAFT.get(receiver) if paper_mission else None
                records.append({
                    "receiver": receiver, "estimator": name, "against": base, "runs": int(p["runs"]),
                    "aircraft": p.get("position"), "aircraft_verdict": _word(p.get("position")),
                    "target_set1": p.get("target_set1"), "target_set2": p.get("target_set2"),
                    "target_verdict": _word(final),
                    "rms_position_ft": float(r["rms_position_ft"]),
                    "rms_position_ft_against": float(ests[base]["rms_position_ft"]),
                    "paper_rms_position_ft": paper[1] if paper else None,
                    "improvement_pct_against": (float(ests[base]["improvement_pct"])
                                                if "improvement_pct" in ests[base] else None),
                    "paper_improvement_pct": PAPER_TARGET_IMPROVEMENT_PCT.get(receiver) if paper_mission else None,
                })
    sentences = []
    for base, words in BASES.items():
        recs = [x for x in records if x["against"] == base]
        if not recs:
            continue
        parts = []
        for what, field in (("aircraft position", "aircraft_verdict"), ("final target", "target_verdict")):
            counts = {w: [f"{x['estimator']} ({x['receiver']})" for x in recs if x[field] == w]
                      for w in ("better", "tie", "worse")}
            said = [f"{w} for {', '.join(v)}" for w, v in counts.items() if v]
            if said:
                parts.append(f"{what}: " + "; ".join(said))
        few = sorted({f"{x['estimator']} ({x['runs']} run{'' if x['runs'] == 1 else 's'})"
                      for x in recs if x["aircraft_verdict"] == "too few runs"})
        if few:
            parts.append("no interval (fewer than 3 paired runs) for " + ", ".join(few))
        if parts:
            parts = [p[0].upper() + p[1:] for p in parts]
            sentences.append(f"Against {words}, on the same runs (paired 95 % intervals). " + ". ".join(parts) + ".")
    paired = [x["runs"] for x in records if x["aircraft_verdict"] != "too few runs"]
    if paired and min(paired) < ROUGH_BELOW_RUNS:
        sentences.append(f"With {min(paired)} paired runs the intervals are rough (a bootstrap of a few runs "
                         f"understates its own spread); a study of {ROUGH_BELOW_RUNS} or more runs "
                         "(fgsar study --runs 50) gives a verdict to rely on.")
    ours = {x["receiver"]: x["improvement_pct_against"] for x in records if x["against"] == "ekf-paper"}
    if ours and paper_mission:
        pairs = [f"{rc} {PAPER_TARGET_IMPROVEMENT_PCT[rc]:.0f} % ({'—' if v is None else f'{v:.0f} %'})"
                 for rc, v in ours.items() if rc in PAPER_TARGET_IMPROVEMENT_PCT]
        sentences.append("The paper's EKF improved the target from the first to the second SAR set by "
                         + ", ".join(pairs) + " (ours, the same reduced-order filter, in brackets).")
    # How good a baseline our reduced-order filter is, on the paper's own aircraft figure: the
    # graph's aircraft ratio against it is only as telling as the filter is close to the paper's.
    base = {x["receiver"]: x["rms_position_ft_against"] for x in records
            if x["against"] == "ekf-paper" and x["receiver"] in PAPER_AIRCRAFT}
    if base and paper_mission:
        said = ", ".join(f"{rc} {v:.1f} ft ({PAPER_AIRCRAFT[rc][1]:.1f})" for rc, v in base.items())
        weak = [rc for rc, v in base.items() if v > WEAKER_THAN_PAPER_RATIO * PAPER_AIRCRAFT[rc][1]]
        # The runs the filter's own figure is over (all of its runs, not a pairing's: the demo pairs
        # iSAM2 with it on one run of three); rows without the count: its widest pairing's.
        def own_runs(rc):
            paired = [x["runs"] for x in records if x["receiver"] == rc and x["against"] == "ekf-paper"]
            return int(rows[rc]["ekf-paper"].get("runs", max(paired)))

        runs = min(own_runs(rc) for rc in base)
        text = f"Our reduced-order filter's aircraft RMS position over the window: {said} (the paper's in brackets)"
        if runs < ROUGH_BELOW_RUNS:  # a few runs' RMS of slowly varying errors is too rough to judge it by
            text += f"; {runs} run{' is' if runs == 1 else 's are'} too few to judge the baseline by"
        elif weak:
            text += (f"; where ours is well above the paper's ({', '.join(weak)}), part of the graph's aircraft gain "
                     "against it is a filter weaker than the paper's, not the graph")
        sentences.append(text + ".")
    return records, sentences


def nees_outside_sentence(rows):
    """How many of the target NEES figures lie outside their 95 % bands, and how often a consistent
    system would put at least one outside: each figure alone is outside 5 % of the time, so of n
    independent ones at least one is 1 - 0.95^n of the time (the figures of one receiver share its
    runs, so they are not independent; the number is a guide, not a test)."""
    cells = [(r["target_nees"], r["nees_band"]) for ests in rows.values() for r in ests.values()
             if np.isfinite(r.get("target_nees", np.nan))]
    if not cells:
        return ""
    out = sum(not lo <= v <= hi for v, (lo, hi) in cells)
    return (f"{out} of the {len(cells)} target NEES figures {'lies' if out == 1 else 'lie'} outside their band; "
            "for a consistent system "
            f"each is outside 5 % of the time, and at least one of {len(cells)} independent figures "
            f"{100 * (1 - 0.95 ** len(cells)):.0f} % of the time.")
