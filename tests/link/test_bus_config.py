"""Bus choice as python-can users have it: its config file and CAN_* environment, and a bit rate.

The environment and HOME (where python-can looks for ``~/.canrc``) are the
test's own (``monkeypatch.setenv``): the configuration under test is the
user's, not a module's globals.
"""

from __future__ import annotations

import time
from pathlib import Path

import can
import pytest

from link.bus import UDP_GROUP, open_bus, python_can_config, resolve_bus
from link.errors import BusSpecError

ENV = ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG")


@pytest.fixture
def clean_env(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Path:
    """No CAN_* variable, and a HOME of the test's own (no ~/.canrc unless the test writes one)."""
    for name in ENV:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    return tmp_path


def test_no_python_can_configuration_falls_back_to_the_command_default(clean_env: Path):
    assert python_can_config() is None
    assert resolve_bus(None, fallback="udp") == ("udp", None)


def test_environment_names_the_bus_when_no_bus_is_given(clean_env: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("CAN_INTERFACE", "slcan")
    monkeypatch.setenv("CAN_CHANNEL", "/dev/ttyACM0")
    monkeypatch.setenv("CAN_BITRATE", "500000")
    assert resolve_bus(None, fallback="udp") == ("slcan:/dev/ttyACM0", 500000)
    # --bus wins over the environment; --bitrate over CAN_BITRATE
    assert resolve_bus("pcan:PCAN_USBBUS1", fallback="udp", bitrate=250000) == ("pcan:PCAN_USBBUS1", 250000)
    assert resolve_bus(None, fallback="udp", bitrate=1_000_000) == ("slcan:/dev/ttyACM0", 1_000_000)


def test_canrc_file_names_the_bus(clean_env: Path):
    (clean_env / ".canrc").write_text("[default]\ninterface = socketcan\nchannel = can0\nbitrate = 500000\n")
    # socketcan's bit rate is the kernel's (ip link): python-can's bitrate key is dropped for it
    assert resolve_bus(None, fallback="udp") == ("socketcan:can0", None)


def test_udp_multicast_in_the_configuration_only_on_the_interface_local_group(clean_env: Path,
                                                                            monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("CAN_INTERFACE", "udp_multicast")
    monkeypatch.setenv("CAN_CHANNEL", UDP_GROUP)
    monkeypatch.setenv("CAN_CONFIG", '{"port": 47123}')
    assert resolve_bus(None, fallback="virtual") == ("udp:47123", None)
    monkeypatch.setenv("CAN_CHANNEL", "224.0.0.1")  # what odrive-can's CI bus would join: refused
    with pytest.raises(BusSpecError, match="interface-local group"):
        resolve_bus(None, fallback="virtual")


def test_unknown_interface_in_the_configuration_is_a_bus_spec_error(clean_env: Path,
                                                                   monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("CAN_INTERFACE", "nosuchbus")
    with pytest.raises(BusSpecError, match="python-can's configuration"):
        resolve_bus(None, fallback="udp")


@pytest.mark.parametrize(("spec", "why"), [("socketcan:can0", "ip link"), ("udp:47000", "udp has no"),
                                           ("virtual", "in-process")])
def test_bit_rate_for_an_interface_that_does_not_set_one_is_refused(spec: str, why: str):
    with pytest.raises(BusSpecError, match=why):
        resolve_bus(spec, fallback="udp", bitrate=500000)
    with pytest.raises(BusSpecError, match=why):
        open_bus(spec, bitrate=500000)


@pytest.mark.parametrize("bad", [0, -1, True])
def test_bit_rate_must_be_a_positive_integer(bad: int):
    with pytest.raises(BusSpecError, match="positive integer"):
        resolve_bus("slcan:/dev/ttyACM0", fallback="udp", bitrate=bad)


def test_bit_rate_reaches_an_interface_that_sets_it():
    # python-can's slcan on pyserial's loop:// port: the adapter commands it writes come back
    # on the loop. 500 kbit/s is SLCAN's "S6" (python-can's table).
    bus = open_bus("slcan:loop://", bitrate=500000)
    try:
        assert isinstance(bus, can.BusABC)
        time.sleep(0.05)
        port = bus.serialPortOrig  # type: ignore[attr-defined]
        written = port.read(port.in_waiting)
        assert b"S6\r" in written
    finally:
        bus.shutdown()
