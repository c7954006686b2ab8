"""Models: the Earth (:mod:`.earth`), random processes (:mod:`.processes`), attitude helpers
(:mod:`.attitude`), the strapdown mechanization (:mod:`.strapdown`), the measurement functions
``h(x)`` (:mod:`.measurements`) and the noise both estimators assume (:mod:`.noise`)."""
