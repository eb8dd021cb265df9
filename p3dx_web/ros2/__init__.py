"""ROS 2 output (`--ros2`): a node named `p3dx` in a process of its own, fed by the event bus.

Only `node.py` imports rclpy, and it runs in the child process; the server side
(`bridge.py`, `environment.py`, `params.py`) needs nothing from ROS, so the
default install and the server process stay free of it.
"""
