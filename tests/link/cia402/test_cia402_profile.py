"""CiA 402 words: statusword patterns (CiA 402-2 table 30) and controlword commands (table 31), by hand."""

from __future__ import annotations

import pytest

from link.cia402 import profile as p
from link.cia402.profile import Command, State402


@pytest.mark.parametrize(("word", "state"), [
    # Bits 6, 5, 3..0 of table 30; the others (voltage 4, warning 7, remote 9, target reached 10...) ignored.
    (0x0000, State402.NOT_READY_TO_SWITCH_ON),   # x0xx 0000
    (0x0040, State402.SWITCH_ON_DISABLED),       # x1xx 0000
    (0x1240, State402.SWITCH_ON_DISABLED),       # the same with remote (bit 9) and speed = 0 (bit 12)
    (0x0021, State402.READY_TO_SWITCH_ON),       # x01x 0001
    (0x0031, State402.READY_TO_SWITCH_ON),       # ... with voltage enabled (bit 4)
    (0x0023, State402.SWITCHED_ON),              # x01x 0011
    (0x0027, State402.OPERATION_ENABLED),        # x01x 0111
    (0x0637, State402.OPERATION_ENABLED),        # 0x37 = 0011 0111, plus bits 9 and 10
    (0x0007, State402.QUICK_STOP_ACTIVE),        # x00x 0111
    (0x000F, State402.FAULT_REACTION_ACTIVE),    # x0xx 1111
    (0x0008, State402.FAULT),                    # x0xx 1000
    (0x0218, State402.FAULT),                    # ... with voltage and remote
])
def test_state_of_reads_each_pattern_of_table_30(word: int, state: State402) -> None:
    assert p.state_of(word) is state


@pytest.mark.parametrize("word", [0x0048, 0x0061, 0x0049])
def test_state_of_a_pattern_no_state_has_is_none(word: int) -> None:
    # 0x48: bit 6 and bit 3 (neither SOD's 0x40 nor FAULT's 0x08 under mask 0x4F); 0x61: RTSO with bit 6;
    # 0x49: bits 6, 3, 0.
    assert p.state_of(word) is None


@pytest.mark.parametrize("state", list(State402))
def test_statusword_of_is_read_back_as_its_state(state: State402) -> None:
    assert p.state_of(p.statusword_of(state, voltage_enabled=True, warning=True, target_reached=True,
                                      speed_zero=True)) is state


def test_statusword_of_operation_enabled_with_voltage_is_0x0237() -> None:
    # 0x27 (table 30) | 0x10 (voltage enabled) | 0x200 (remote) = 0x237.
    assert p.statusword_of(State402.OPERATION_ENABLED, voltage_enabled=True) == 0x0237


@pytest.mark.parametrize(("cw", "cmd"), [
    (0x0006, Command.SHUTDOWN), (0x000E, Command.SHUTDOWN),            # 0 x 1 1 0
    (0x0007, Command.SWITCH_ON),                                       # 0 0 1 1 1
    (0x000F, Command.ENABLE_OPERATION),                                # 0 1 1 1 1
    (0x0000, Command.DISABLE_VOLTAGE), (0x0001, Command.DISABLE_VOLTAGE),
    (0x0004, Command.DISABLE_VOLTAGE), (0x000D, Command.DISABLE_VOLTAGE),  # 0 x x 0 x
    (0x0002, Command.QUICK_STOP), (0x0003, Command.QUICK_STOP), (0x000B, Command.QUICK_STOP),  # 0 x 0 1 x
])
def test_command_of_reads_each_command_of_table_31(cw: int, cmd: Command) -> None:
    assert p.command_of(cw, previous=0x0000) is cmd


def test_fault_reset_is_bit_7s_rising_edge_only() -> None:
    assert p.command_of(0x0080, previous=0x0000) is Command.FAULT_RESET
    assert p.command_of(0x008F, previous=0x000F) is Command.FAULT_RESET
    assert p.command_of(0x0080, previous=0x0080) is Command.NONE  # held high: no second reset


def test_the_masters_controlwords_are_the_commands_they_name() -> None:
    assert p.command_of(p.CW_SHUTDOWN, 0) is Command.SHUTDOWN
    assert p.command_of(p.CW_SWITCH_ON, 0) is Command.SWITCH_ON
    assert p.command_of(p.CW_ENABLE_OPERATION, 0) is Command.ENABLE_OPERATION
    assert p.command_of(p.CW_DISABLE_VOLTAGE, 0) is Command.DISABLE_VOLTAGE
    assert p.command_of(p.CW_QUICK_STOP, 0) is Command.QUICK_STOP
    assert p.command_of(p.CW_FAULT_RESET, 0) is Command.FAULT_RESET


def test_nmt_state_names() -> None:
    assert p.nmt_state_name(5) == "OPERATIONAL" and p.nmt_state_name(0x7F) == "PRE_OPERATIONAL"
    assert p.nmt_state_name(0x12) == "UNKNOWN 0x12"
