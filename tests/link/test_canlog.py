"""Frame logger: python-can writers, caller timestamps, direction, exact counts."""

from __future__ import annotations

import gzip

import can
import pytest

from link.canlog import CanLogger, LogFormatError
from link.errors import LinkError

TX = can.Message(arbitration_id=0x02D, data=bytes.fromhex("0000c03f00000000"),
                 is_extended_id=False)
RX = can.Message(arbitration_id=0x029, data=bytes.fromhex("000020c00000803e"),
                 is_extended_id=False)
REQ = can.Message(arbitration_id=0x037, is_remote_frame=True, dlc=8, is_extended_id=False)
ESTOP = can.Message(arbitration_id=0x022, data=b"", is_extended_id=False)

RECORDS = [(TX, 0.0, False), (RX, 0.01, True), (REQ, 0.02, False), (ESTOP, 0.02, False),
           (RX, 1.5, True)]


def _write(path, records=RECORDS) -> CanLogger:
    with CanLogger(path) as log:
        for msg, t, is_rx in records:
            assert log.write(msg, t, is_rx=is_rx)
    return log


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_records_read_back_with_direction_ids_and_data(tmp_path, suffix):
    path = tmp_path / f"frames{suffix}"
    log = _write(path)
    assert log.records_written == len(RECORDS) and log.write_errors == 0
    back = list(can.LogReader(path))
    assert len(back) == len(RECORDS)
    for got, (msg, _, is_rx) in zip(back, RECORDS, strict=True):
        assert got.arbitration_id == msg.arbitration_id
        assert got.is_rx == is_rx
        assert got.is_remote_frame == msg.is_remote_frame
        assert not got.is_extended_id
        if not msg.is_remote_frame:
            assert bytes(got.data) == bytes(msg.data)
        elif suffix != ".log":
            assert got.dlc == 8  # candump's "R" cannot carry the DLC (module Notes)


@pytest.mark.parametrize("suffix", [".log", ".blf"])
def test_caller_timestamps_are_kept(tmp_path, suffix):
    path = tmp_path / f"frames{suffix}"
    _write(path)
    got = [m.timestamp for m in can.LogReader(path)]
    assert got == pytest.approx([t for _, t, _ in RECORDS], abs=1e-6)


def test_asc_timestamps_are_relative_to_the_first_record(tmp_path):
    path = tmp_path / "frames.asc"
    _write(path, [(m, t + 100.0, rx) for m, t, rx in RECORDS])
    got = [m.timestamp for m in can.LogReader(path)]
    assert got == pytest.approx([t for _, t, _ in RECORDS], abs=1e-6)


def test_candump_log_of_same_records_is_byte_identical(tmp_path):
    _write(tmp_path / "a.log")
    _write(tmp_path / "b.log")
    a = (tmp_path / "a.log").read_bytes()
    assert a == (tmp_path / "b.log").read_bytes()
    # candump -L lines with direction flags, e.g. "(0.000000) vcan0 02D#0000C03F00000000 T"
    assert a.splitlines()[0] == b"(0.000000) vcan0 02D#0000C03F00000000 T"
    assert a.splitlines()[1].endswith(b" R")


def test_write_does_not_modify_the_callers_message(tmp_path):
    msg = can.Message(arbitration_id=0x02D, data=b"\x01", is_extended_id=False, timestamp=5.0)
    with CanLogger(tmp_path / "x.log") as log:
        log.write(msg, 0.25, is_rx=False)
    assert (msg.timestamp, msg.is_rx) == (5.0, True)


def test_unknown_suffix_raises_log_format_error(tmp_path):
    with pytest.raises(LogFormatError):
        CanLogger(tmp_path / "frames.xyz")


def test_write_after_close_raises_and_close_is_idempotent(tmp_path):
    log = _write(tmp_path / "x.log")
    log.close()
    assert log.closed
    with pytest.raises(LinkError):
        log.write(TX, 2.0, is_rx=False)
    assert log.records_written == len(RECORDS)


class _FailingWriter:
    def on_message_received(self, msg: can.Message) -> None:
        raise OSError(28, "No space left on device")

    def stop(self) -> None:
        pass


def test_writer_error_is_counted_not_raised_and_not_counted_as_written(tmp_path):
    log = CanLogger(tmp_path / "x.log")
    log._writer.stop()  # noqa: SLF001 - swap in a writer that fails like a full disk
    log._writer = _FailingWriter()  # type: ignore[assignment]  # noqa: SLF001
    assert log.write(TX, 0.0, is_rx=False) is False
    assert (log.records_written, log.write_errors) == (0, 1)
    log.close()



# ---------------------------------------------------------------- the writer, as can.Logger chooses it

def _counting_logger(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """A fresh cache of writers, and the paths can.Logger is called with from here on."""
    from link import canlog

    monkeypatch.setattr(canlog, "_OWN_WRITERS", {})
    calls: list[str] = []
    logger = can.Logger

    def counting(path, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(str(path))
        return logger(path, **kwargs)

    monkeypatch.setattr(can, "Logger", counting)
    return calls


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf", ".csv", ".trc", ".LOG"])
def test_python_cans_own_writer_is_asked_of_can_logger_once_per_suffix(tmp_path, monkeypatch, suffix):
    reference = can.Logger(str(tmp_path / f"ref{suffix}"))
    reference.stop()
    calls = _counting_logger(monkeypatch)
    for name in ("a", "b", "c"):
        with CanLogger(tmp_path / f"{name}{suffix}") as log:
            assert type(log._writer) is type(reference)
    # can.Logger (which looks through every entry point for plugins) for the first file only.
    assert calls == [str(tmp_path / f"a{suffix}")]
    # The writers made directly write what can.Logger's does (the deterministic formats).
    if suffix.lower() == ".log":
        _write(tmp_path / "d.log")
        _write(tmp_path / "e.log")
        assert (tmp_path / "d.log").read_bytes() == (tmp_path / "e.log").read_bytes()


def test_compressed_plugin_and_unknown_suffixes_go_through_can_logger_every_time(tmp_path, monkeypatch):
    calls = _counting_logger(monkeypatch)
    for name in ("a", "b"):
        _write(tmp_path / f"{name}.log.gz")
    # Still compressed, every time (can.Logger wraps the file).
    assert gzip.decompress((tmp_path / "b.log.gz").read_bytes()).splitlines()[0] == (
        b"(0.000000) vcan0 02D#0000C03F00000000 T")
    for _ in range(2):
        with pytest.raises(LogFormatError):
            CanLogger(tmp_path / "frames.xyz")
    assert calls == [str(tmp_path / n) for n in ("a.log.gz", "b.log.gz", "frames.xyz", "frames.xyz")]


def test_a_plugins_writer_is_asked_of_can_logger_every_time(tmp_path, monkeypatch):
    from link import canlog

    monkeypatch.setattr(canlog, "_OWN_WRITERS", {})
    calls: list[str] = []

    class PluginWriter(_FailingWriter):
        pass

    def plugin_logger(path, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(str(path))
        return PluginWriter()

    monkeypatch.setattr(can, "Logger", plugin_logger)
    for name in ("a", "b"):
        with CanLogger(tmp_path / f"{name}.plug") as log:
            assert type(log._writer) is PluginWriter
    assert len(calls) == 2
