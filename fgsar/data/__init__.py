"""Data files: Mission and Truth (:mod:`.mission`), Estimate (:mod:`.estimate`), and atomic
writes (:mod:`.io`). What the estimators read and write; ``docs/mission-format.md``."""

from fgsar.data.estimate import Estimate, read_estimate, write_estimate
from fgsar.data.mission import (
           Mission,
           Truth,
           read_mission,
           read_truth,
           validate_mission,
           write_mission,
           write_truth,
)

__all__ = ["Estimate", "Mission", "Truth", "read_estimate", "read_mission", "read_truth", "validate_mission",
           "write_estimate", "write_mission", "write_truth"]
