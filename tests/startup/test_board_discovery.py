"""`--serial auto` finds the board by its USB id with pyserial's own ListPortInfo objects, never
takes another port, and says in one line what it looked for; `--list-ports` prints what it sees."""

from __future__ import annotations

import subprocess
import sys
import threading
from pathlib import Path

import pytest
import serial.tools.list_ports
from serial.tools.list_ports_common import ListPortInfo

from p3dx_web.cli import main
from p3dx_web.core.settings import Settings
from p3dx_web.link import ports
from p3dx_web.startup import commands

REPO = Path(__file__).resolve().parents[2]
CLI = "import sys; from p3dx_web.cli import main; sys.exit(main())"


def usb_port(device: str, vid: int, pid: int, serial_number: str | None = None,
             product: str = "STM32 STLink") -> ListPortInfo:
    """A port as pyserial's list_ports_linux describes a USB device (its own class)."""
    info = ListPortInfo(device, skip_link_detection=True)
    info.vid, info.pid, info.serial_number = vid, pid, serial_number
    info.product, info.manufacturer = product, "STMicroelectronics"
    info.subsystem = "usb"
    info.description = product
    info.hwid = info.usb_info()
    return info


NUCLEO = usb_port("/dev/ttyACM0", 0x0483, 0x374B, "066DFF535155878281151932")
STLINK_V3 = usb_port("/dev/ttyACM1", 0x0483, 0x374E, "003A00283438510A33353533")
NOT_THE_BOARD = [
    usb_port("/dev/ttyACM2", 0x0483, 0x5740, "STM32CDC", "STM32 Virtual ComPort"),  # ST, no ST-LINK
    usb_port("/dev/ttyUSB0", 0x0403, 0x6001, "A50285BI", "FT232R USB UART"),
    usb_port("/dev/ttyUSB1", 0x10C4, 0xEA60, "0001", "CP2102 USB to UART"),
    usb_port("/dev/ttyACM3", 0x2341, 0x0043, "55739323", "Arduino Uno"),
    usb_port("/dev/ttyACM4", 0x1366, 0x0105, "000683", "J-Link"),
    ListPortInfo("/dev/ttyS0", skip_link_detection=True),  # not USB at all
]


def listing(*found: ListPortInfo) -> ports.Comports:
    return lambda: list(found)


@pytest.mark.parametrize("product", [0x374B, 0x374E, 0x374F, 0x3752, 0x3753])
def test_every_st_link_product_is_the_board(product: int) -> None:
    board = usb_port("/dev/ttyACM7", 0x0483, product, "X1")
    assert ports.pick_board(listing(*NOT_THE_BOARD, board)) == "/dev/ttyACM7"


def test_nothing_else_is_ever_picked() -> None:
    assert ports.find_boards(listing(*NOT_THE_BOARD)) == []
    with pytest.raises(ports.NoBoard) as none:
        ports.pick_board(listing(*NOT_THE_BOARD))
    line = str(none.value)
    assert "\n" not in line
    assert "no robot board found" in line and "0483:374B/374E/374F/3752/3753" in line
    assert "--wait" in line and "--serial" in line and "--list-ports" in line


def test_several_boards_are_listed_with_serial_numbers() -> None:
    with pytest.raises(ports.NoBoard) as several:
        ports.pick_board(listing(STLINK_V3, *NOT_THE_BOARD, NUCLEO))
    line = str(several.value)
    assert line.startswith("2 robot boards found")
    assert "/dev/ttyACM0" in line and "066DFF535155878281151932" in line
    assert "/dev/ttyACM1" in line and "003A00283438510A33353533" in line
    assert "--serial DEVICE" in line and "ttyUSB0" not in line


def test_the_cli_says_so_in_one_line_and_exits_2(monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(serial.tools.list_ports, "comports", listing(*NOT_THE_BOARD))
    assert main(["--port", "0", "--no-viser", "--no-foxglove"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.strip().splitlines()) == 1
    assert err.startswith("p3dx-web: no robot board found: looked for an ST-LINK")
    monkeypatch.setattr(serial.tools.list_ports, "comports", listing(NUCLEO, STLINK_V3))
    assert main(["--serial", "auto", "--port", "0", "--no-viser", "--no-foxglove"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "066DFF535155878281151932" in err


def test_list_ports_marks_the_board(monkeypatch: pytest.MonkeyPatch,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(serial.tools.list_ports, "comports", listing(*NOT_THE_BOARD, NUCLEO))
    assert main(["--list-ports"]) == 0
    lines = capsys.readouterr().out.splitlines()
    marked = [line for line in lines if line.startswith("board")]
    assert len(marked) == 1 and "/dev/ttyACM0" in marked[0] and "0483:374B" in marked[0]
    assert "serial 066DFF535155878281151932" in marked[0]
    assert any("/dev/ttyUSB0" in line and "0403:6001" in line for line in lines)
    assert len(lines) == len(NOT_THE_BOARD) + 1
    monkeypatch.setattr(serial.tools.list_ports, "comports", listing(*NOT_THE_BOARD))
    assert main(["--list-ports"]) == 0
    assert "none of these is the board" in capsys.readouterr().out.splitlines()[-1]


def test_list_ports_on_this_machine_through_the_real_cli() -> None:
    """What this machine really has (no board here, or one): exit 0, nothing on stderr."""
    done = subprocess.run([sys.executable, "-c", CLI, "--list-ports"], capture_output=True,
                          text=True, timeout=60, cwd=REPO)
    assert done.returncode == 0 and done.stderr == ""
    seen = list(serial.tools.list_ports.comports())
    lines = done.stdout.splitlines()
    if not seen:
        assert lines == [ports.list_lines(listing())[0]]
    else:
        for port in seen:
            assert any(port.device in line for line in lines)


def test_wait_waits_until_the_board_appears() -> None:
    plugged = threading.Event()

    def comports() -> list[ListPortInfo]:
        return [*NOT_THE_BOARD, NUCLEO] if plugged.is_set() else list(NOT_THE_BOARD)

    looks: list[int] = []

    def counting() -> list[ListPortInfo]:
        looks.append(1)
        if len(looks) >= 3:
            plugged.set()  # the robot is switched on during the third look
        return comports()

    settings = Settings(serial="auto", wait=True)
    assert commands.resolve_serial(settings, counting) == "/dev/ttyACM0"
    assert plugged.is_set()


def test_wait_does_not_choose_among_several() -> None:
    settings = Settings(serial="auto", wait=True)
    with pytest.raises(ports.NoBoard, match="2 robot boards"):
        commands.resolve_serial(settings, listing(NUCLEO, STLINK_V3))


def test_wait_needs_auto(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--serial", "/dev/ttyACM0", "--wait"]) == 2
    assert "--wait" in capsys.readouterr().err
