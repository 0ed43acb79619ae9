"""Sensor presence and the operating mode of a vehicle's estimator (book section 12.5)."""
