"""Sensor truth models: IMU, baro, GPS, SAR (the simulator's side of the study)."""

from __future__ import annotations

from fgsar.simulation.sensors.baro import BaroErrorModel
from fgsar.simulation.sensors.imu import ImuErrorModel
from fgsar.simulation.sensors.sar import SarErrorModel

#: The reference study's truth-model state counts (paper.md): INS / GPS / SAR / total.
PAPER_TRUTH_STATES = {"sgps": (39, 30, 6, 75), "dgps": (39, 22, 6, 67), "cpgps": (39, 24, 6, 69)}


def truth_state_table(receiver: str, channels: int = 4):
    """Rows ``(group, state, count)`` of the simulator's truth model for a receiver.

    The navigation errors are states of the truth model too: the simulator
    does not add them, they arise from integrating the corrupted IMU.
    """
    rows = [("INS", "position, velocity, attitude errors", 9)]
    rows += [("INS", name, k) for name, k in ImuErrorModel.STATES]
    rows += [("INS", name, k) for name, k in BaroErrorModel.STATES]
    rows += [
        ("GPS", "rover clock bias and drift", 2),
        ("GPS", "satellite clock (Gauss-Markov), per channel", channels),
        ("GPS", "ephemeris error x/y/z (Gauss-Markov), per channel", 3 * channels),
        ("GPS", "ionosphere zenith delay (Gauss-Markov), per channel", channels),
        ("GPS", "troposphere zenith residual at the rover (Gauss-Markov)", 1),
        ("GPS", "code-tracking loop (Gauss-Markov), per channel", channels),
    ]
    if receiver in ("dgps", "cpgps"):
        rows += [
            ("GPS", "reference-station clock bias and drift", 2),
            ("GPS", "reference-station troposphere residual", 1),
            ("GPS", "ionosphere decorrelation rover-station, per channel", channels),
        ]
    if receiver == "cpgps":
        rows += [("GPS", "integer ambiguities, rover and station (random constants)", 2 * channels)]
    rows += [("SAR", name, k) for name, k in SarErrorModel.STATES]
    rows += [("SAR", "target position x/y/z (random constants)", 3)]
    return rows


def truth_state_counts(receiver: str, channels: int = 4):
    """(INS, GPS, SAR, total) counts of :func:`truth_state_table`."""
    rows = truth_state_table(receiver, channels)
    counts = [sum(k for g, _, k in rows if g == grp) for grp in ("INS", "GPS", "SAR")]
    return (*counts, sum(counts))
