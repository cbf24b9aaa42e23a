"""LockstepBus: python-can ``virtual``'s delivery, without its per-frame costs (the contract suite
in tests/link/test_bus_contract.py runs against it too)."""

from __future__ import annotations

import threading
import time
import uuid

import can
import pytest

from hil_sim.emulator.lockstep_bus import LockstepBus


def _channel() -> str:
    return uuid.uuid4().hex


def test_every_other_handle_gets_its_own_copy_and_the_sender_none() -> None:
    ch = _channel()
    with LockstepBus(ch) as a, LockstepBus(ch) as b, LockstepBus(ch) as c:
        sent = can.Message(arbitration_id=0x2D, data=bytearray(b"\x01\x02"), is_extended_id=False, timestamp=1.25)
        a.send(sent)
        sent.data[0] = 0xFF  # the sender reuses its message: what was sent must not change
        got_b, got_c = b.recv(timeout=0.0), c.recv(timeout=0.0)
        assert got_b is not None and got_c is not None and got_b is not got_c
        for got in (got_b, got_c):
            assert bytes(got.data) == b"\x01\x02" and got.arbitration_id == 0x2D and got.dlc == 2
            assert got.is_rx and got.channel == ch
            assert got.timestamp == 1.25  # kept: in lockstep, the simulated time it was sent at
        assert a.recv(timeout=0.0) is None


def test_receive_own_messages_loops_a_copy_back_marked_as_sent() -> None:
    with LockstepBus(_channel(), receive_own_messages=True) as a:
        a.send(can.Message(arbitration_id=0x11, is_remote_frame=True, dlc=8, is_extended_id=False))
        back = a.recv(timeout=0.0)
        assert back is not None and back.is_remote_frame and back.dlc == 8 and not back.is_rx


def test_channels_are_separate_and_a_shut_handle_leaves_its_channel() -> None:
    ch = _channel()
    a, b = LockstepBus(ch), LockstepBus(ch)
    with LockstepBus(_channel()) as other:
        a.send(can.Message(arbitration_id=1, is_extended_id=False))
        assert other.recv(timeout=0.0) is None
    b.shutdown()
    b.shutdown()  # idempotent
    a.send(can.Message(arbitration_id=2, is_extended_id=False))  # nobody listens: not an error
    with pytest.raises(can.CanOperationError):
        b.send(can.Message(arbitration_id=3, is_extended_id=False))
    with pytest.raises(can.CanOperationError):
        b.recv(timeout=0.0)
    a.shutdown()


def test_python_can_filters_apply_as_on_any_bus() -> None:
    ch = _channel()
    with LockstepBus(ch) as a, LockstepBus(ch, can_filters=[{"can_id": 0x0D, "can_mask": 0x1F}]) as b:
        for arb in (0x09, 0x0D, 0x2D, 0x29):
            a.send(can.Message(arbitration_id=arb, is_extended_id=False))
        got = []
        # A generous timeout: python-can's recv skips filtered frames only while time remains.
        while (m := b.recv(timeout=0.5)) is not None:
            got.append(m.arbitration_id)
        assert got == [0x0D, 0x2D]  # command 0x0D of nodes 0 and 1 only


def test_recv_with_a_timeout_wakes_on_a_frame_from_another_thread() -> None:
    ch = _channel()
    with LockstepBus(ch) as a, LockstepBus(ch) as b:
        timer = threading.Timer(0.05, a.send, args=(can.Message(arbitration_id=7, is_extended_id=False),))
        timer.start()
        t0 = time.monotonic()
        got = b.recv(timeout=10.0)
        timer.join()
        assert got is not None and got.arbitration_id == 7
        assert time.monotonic() - t0 < 9.0  # woken by the frame, not by the timeout
        t1 = time.monotonic()
        assert b.recv(timeout=0.05) is None and time.monotonic() - t1 >= 0.04
