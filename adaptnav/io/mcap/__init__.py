"""wire-v1 recordings as MCAP files: :mod:`.recording` (writing, crash-safe, and reading in log-time
order) on :mod:`.framing` (the MCAP records of the hot paths)."""
