"""The Rerun dashboards: entity layout (:mod:`.entities`), colours (:mod:`.styles`), the blueprint
(:mod:`.blueprint`), the batched logger (:mod:`.log`), reading an .rrd back (:mod:`.readback`) and
headless screenshots (:mod:`.screenshot`)."""
