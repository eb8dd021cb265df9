"""The firmware's power-up defaults and result names, as firmware.md and protocol.md give them."""

import math

from protocol import DEFAULT_LED, DEFAULT_PID, DEFAULT_ROBOT, PidConstants, Result, result_name


def test_power_up_defaults_match_the_firmware_table() -> None:
    assert DEFAULT_ROBOT.baseline == 0.3
    assert DEFAULT_ROBOT.wheel_circumference_left == DEFAULT_ROBOT.wheel_circumference_right
    assert math.isclose(DEFAULT_ROBOT.wheel_circumference_left, 0.2 * math.pi)
    assert (DEFAULT_ROBOT.ticks_per_revolution_left, DEFAULT_ROBOT.ticks_per_revolution_right) \
        == (19150, 19150)
    gains = PidConstants(0.1, 0.1, 0.1)
    assert (DEFAULT_PID.left, DEFAULT_PID.right, DEFAULT_PID.cross) == (gains, gains, gains)
    assert (DEFAULT_LED.voltage_red, DEFAULT_LED.voltage_orange, DEFAULT_LED.voltage_hysteresis,
            DEFAULT_LED.update_period) == (11.5, 12.5, 0.05, 200)


def test_result_names_known_and_unknown() -> None:
    assert result_name(0) == "Ok"
    assert result_name(Result.Error_Command_NotAvailable) == "Error_Command_NotAvailable"
    assert result_name(200) == "Unknown_200"
