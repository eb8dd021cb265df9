"""Server-run motions: pure planners and the runner that drives them."""
