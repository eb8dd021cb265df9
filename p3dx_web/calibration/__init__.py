"""Odometry calibration: UMBmark (Borenstein & Feng 1996) and a wheel check, run by the server."""
