"""The host's own pose: the dead reckoner and the odometry fed from the link."""
