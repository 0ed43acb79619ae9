"""Adapters by technology; the estimator itself (:mod:`adaptnav.engine`) does no I/O.

* :mod:`adaptnav.io.mcap`: wire-v1 recordings (MCAP, one JSON channel per key expression),
  crash-safe writing and fast reading;
* :mod:`adaptnav.io.zenoh`: the daemon (a Zenoh router around the one ingest of
  :mod:`adaptnav.wire.ingest`), its configuration and security, sensor publishers and listeners;
* :mod:`adaptnav.io.rerun`: the dashboards (entity layout, styles, blueprint, logger, reading back,
  headless screenshots);
* :mod:`adaptnav.io.sensors`: real sensors (NMEA 0183, gpsd, CSV) to wire-v1 samples;
* :mod:`adaptnav.io.statestore`: the daemon's snapshots, written atomically.
"""
