"""Recording to MCAP (the `record` extra: `mcap`, `foxglove-sdk`): channels, writer, recorder."""
