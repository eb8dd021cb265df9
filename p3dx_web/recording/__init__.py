"""Recording to MCAP (`mcap`, `foxglove-sdk`: default dependencies): channels, writer, recorder."""
