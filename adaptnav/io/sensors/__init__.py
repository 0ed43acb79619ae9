"""Adapters that connect real sensors to the estimator.

The adapter path, for any sensor: a **source** yields raw records (lines of a file, of a serial
device, of gpsd: :mod:`~adaptnav.io.sensors.sources`); a **reader** turns them into measurements
(:mod:`~adaptnav.io.sensors.nmea` for NMEA 0183 GGA/RMC and gpsd JSON,
:mod:`~adaptnav.io.sensors.csv_samples` for timestamped CSV rows, :mod:`~adaptnav.io.sensors.xio` for
the accelerometers and barometer of an x-io IMU export); a **converter** makes wire-v1
:class:`~adaptnav.types.SensorSample` s on the vehicle's common time base and axes
(:mod:`~adaptnav.io.sensors.fixes`: GNSS fixes to east/north in a local tangent frame); a **sink**
(:mod:`~adaptnav.io.sensors.sink`) puts them on Zenoh, holding the sensor's liveliness token, or
writes a wire-v1 MCAP recording. ``adaptnav sensor nmea|gpsd|csv|xio`` wires these together; a new kind
of sensor needs only its reader (and converter), everything after is shared.
"""
