"""p3dx-web: the web dashboard and teleoperation server for the Pioneer-3DX."""

__version__ = "0.1.0"
