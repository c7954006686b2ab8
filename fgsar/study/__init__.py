"""Studies: Monte Carlo runs of scenario x receivers x estimators x seeds (:mod:`.montecarlo`),
on a local pool or a Dask cluster (:mod:`.dask_executor`), stored per run."""
