"""The estimator on Zenoh: the daemon (:mod:`.daemon`) with its bounded inbox (:mod:`.inbox`), health
summary (:mod:`.health`), loss counting (:mod:`.loss`) and fleet partition (:mod:`.partition`); the
session configurations (:mod:`.config`) and their security (:mod:`.security`); sensor publishers
(:mod:`.publisher`) and a listener (:mod:`.collector`)."""
