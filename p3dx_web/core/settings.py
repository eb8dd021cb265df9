"""The server's settings: one `BaseSettings` (env prefix `P3DX_`); the CLI flags map onto it."""

from __future__ import annotations

from pathlib import Path
from typing import Literal, Self

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

HARDWARE_MAX_LINEAR = 1.2
"""m/s: the Pioneer-3DX's top speed; limits above it are refused at start-up."""
HARDWARE_MAX_ANGULAR = 5.2
"""rad/s: about 300 °/s, the Pioneer-3DX's fastest turn."""

DEFAULT_RECORD_MAX_BYTES = 128 << 20
"""bytes: a recording rotates to a new file past this size (or past record_max_seconds)."""
DEFAULT_RECORD_QUOTA_BYTES = 2 << 30
"""bytes: the recordings directory's total; the oldest files are deleted beyond it."""


class Settings(BaseSettings):
    """Everything the server needs to start; every field is also `P3DX_<NAME>` in the env."""

    model_config = SettingsConfigDict(env_prefix="P3DX_", extra="forbid")

    serial: str = "auto"
    """A device, a pyserial URL (socket://HOST:PORT), or "auto": the one board found by its
    USB id (the CLI resolves it; `link/ports.py`)."""
    wait: bool = False
    """With serial "auto": wait for the board to appear instead of stopping at start-up."""
    demo: bool = False
    host: str = "127.0.0.1"
    port: int = Field(8000, ge=0, le=65535)
    viser: bool = True
    viser_port: int = Field(8080, ge=0, le=65535)
    poll_hz: float = Field(50.0, gt=0.0, le=140.0, allow_inf_nan=False)
    crc: bool = True
    firmware: Literal["stock", "fixed"] = "stock"
    """stock: the board's Run → Config is broken, so the server refuses it; fixed: allowed."""
    profile: Path | None = None
    demo_profile: Path | None = None
    """With demo: a TOML whose `[emulator]` table is the emulated robot's physics."""
    demo_in_process: bool = False
    """With demo: the emulator on a thread of the server (tests that reach into its firmware)
    instead of its own process (`p3dx_web.demo`), where a busy server cannot stall it."""
    control_hz: float = Field(96e6 / 65536, gt=0.0, allow_inf_nan=False)
    """Hz: the board's real control-loop rate (firmware.md), for the tick correction."""
    repeated_counts: bool | None = None
    """The firmware repeats each status's partial counts (firmware.md item 5); unset: as
    `firmware` says (stock: yes, fixed: no)."""
    command_timeout: float = Field(0.5, gt=0.0, le=10.0, allow_inf_nan=False)
    transaction_timeout: float = Field(0.05, gt=0.0, le=1.0, allow_inf_nan=False)
    max_linear: float = Field(0.75, gt=0.0, le=HARDWARE_MAX_LINEAR, allow_inf_nan=False)
    """Limits the robot cannot reach are refused (a typo here must not become a wild robot)."""
    max_angular: float = Field(2.0, gt=0.0, le=HARDWARE_MAX_ANGULAR, allow_inf_nan=False)
    max_linear_accel: float = Field(1.0, gt=0.0, allow_inf_nan=False)
    max_angular_accel: float = Field(3.0, gt=0.0, allow_inf_nan=False)
    log_level: Literal["debug", "info", "warning", "error"] = "info"
    token: str | None = None
    private: bool = False
    allow_origin: list[str] = Field(default_factory=list)
    foxglove: bool = True
    """Serve Foxglove live on foxglove_port (foxglove-sdk, a default dependency)."""
    foxglove_port: int = Field(8765, ge=0, le=65535)
    foxglove_control: bool = False
    """Let allowed Foxglove connections drive, call services and set parameters."""
    record: bool = False
    """Record from start-up (the CLI's `--record DIR` sets this and record_dir)."""
    record_dir: Path = Path("recordings")
    record_max_bytes: int = Field(DEFAULT_RECORD_MAX_BYTES, ge=1 << 20)
    record_max_seconds: float = Field(3600.0, gt=0.0, allow_inf_nan=False)
    record_quota_bytes: int = Field(DEFAULT_RECORD_QUOTA_BYTES, ge=1 << 20)
    replay: Path | None = None
    """Serve a recording instead of a robot (read-only)."""
    replay_speed: float = Field(1.0, gt=0.0, le=100.0, allow_inf_nan=False)
    ros2: bool = False
    ros2_command_timeout: float = Field(0.5, gt=0.0, le=10.0, allow_inf_nan=False)
    ros2_domain_id: int | None = Field(None, ge=0, le=232)
    ros2_args: str = ""
    """Extra ROS 2 arguments for the node, as after `--ros-args` (remaps, namespace)."""

    @property
    def counts_repeat(self) -> bool:
        """Whether the reckoner corrects for repeated partial counts on this board."""
        if self.repeated_counts is not None:
            return self.repeated_counts
        return self.firmware == "stock"

    @model_validator(mode="after")
    def _consistent(self) -> Self:
        """Refuse settings that contradict each other."""
        if self.record_quota_bytes < self.record_max_bytes:
            raise ValueError(
                f"P3DX_RECORD_QUOTA_BYTES {self.record_quota_bytes} is below "
                f"P3DX_RECORD_MAX_BYTES {self.record_max_bytes}: one file would not fit"
            )
        return self
