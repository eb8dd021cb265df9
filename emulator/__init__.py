"""A faithful Python emulation of the Pioneer-3DX STM32 firmware, behind a real serial port."""

from .board import Emulator, ReceivedFrame
from .config import EmulatorConfig
from .firmware_state import Mode
from .physics import Pose
from .robot_profile import DEMO_PROFILE_PATH, Profile, load_profile

__all__ = [
    "DEMO_PROFILE_PATH",
    "Emulator",
    "EmulatorConfig",
    "Mode",
    "Pose",
    "Profile",
    "ReceivedFrame",
    "load_profile",
]
