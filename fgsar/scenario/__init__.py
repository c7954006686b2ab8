"""Scenarios: mission definitions in TOML (:mod:`.files`) and the flight profiles they describe
(:mod:`.profile`). The first stage of the data flow: scenario -> simulation -> Mission ->
estimators -> study -> report."""

from fgsar.scenario.files import (
    FORMAT_VERSION,
    MAX_SAR_SAMPLES_PER_COLLECTION,
    MIN_SAR_INTERVAL_S,
    AlignmentModel,
    GpsConfig,
    Look,
    SarConfig,
    Scenario,
    Target,
    load_scenario,
    read_toml,
)

__all__ = [
    "FORMAT_VERSION", "MAX_SAR_SAMPLES_PER_COLLECTION", "MIN_SAR_INTERVAL_S", "AlignmentModel", "GpsConfig", "Look",
    "SarConfig", "Scenario", "Target", "load_scenario", "read_toml",
]
