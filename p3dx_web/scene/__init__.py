"""The viser 3D scene: robot, trail, ground truth; view only."""
