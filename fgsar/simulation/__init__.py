"""Simulation: the sensors' truth models (:mod:`.sensors`; a scenario file configures their error
models) and :func:`fgsar.simulation.simulate.simulate`, which turns a scenario, a receiver and a
seed into a Mission (what the aircraft records) and its Truth."""
