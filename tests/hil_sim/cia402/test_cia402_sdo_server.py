"""The emulated drive's SDO server: CiA 301 7.2.4 frames, golden by hand, over the store built from our EDS."""

from __future__ import annotations

import pytest

from hil_sim.emulator.cia402.objects import ObjectStore
from hil_sim.emulator.cia402.sdo_server import SdoServer
from link.cia402.config import default_eds


@pytest.fixture
def server() -> SdoServer:
    return SdoServer(ObjectStore(default_eds(), 1))


def ask(server: SdoServer, hexframe: str) -> str | None:
    answer = server.handle(bytes.fromhex(hexframe))
    return None if answer is None else answer.hex()


@pytest.mark.parametrize(("request_hex", "answer_hex"), [
    # Upload 0x1000: 0x43 (scs 2, e, s, n = 0), device type 0x00020192 little-endian.
    ("4000100000000000", "4300100092010200"),
    # 0x1017 UNSIGNED16 = 100 (0x64): 0x4B, n = 2.
    ("4017100000000000", "4b17100064000000"),
    # 0x6060 INTEGER8 = 0: 0x4F, n = 3.
    ("4060600000000000", "4f60600000000000"),
    # 0x1018 sub 4, the serial number, $NODEID + 0 for node 1.
    ("4018100400000000", "4318100401000000"),
])
def test_expedited_uploads(server: SdoServer, request_hex: str, answer_hex: str) -> None:
    assert ask(server, request_hex) == answer_hex


def test_expedited_download_stores_and_answers(server: SdoServer) -> None:
    # 0x2B: ccs 1, e, s, n = 2; 0x1017 = 200 (0xC8).
    assert ask(server, "2b171000c8000000") == "6017100000000000"
    assert server.store.get(0x1017) == 200


@pytest.mark.parametrize(("request_hex", "code"), [
    ("2b41600027000000", 0x06010002),  # write the statusword: read-only
    ("4000200000000000", 0x06020000),  # 0x2000: no such object
    ("4018100700000000", 0x06090011),  # 0x1018 sub 7: no such sub-index
    ("2b60600003000000", 0x06070012),  # two bytes for INTEGER8 0x6060: too long
    ("2f001a0005000000", 0x06090031),  # 0x1A00 sub 0 = 5, its HighLimit is 4
    ("a000100000000000", 0x05040001),  # a block upload: not a command this server has
    ("6000000000000000", 0x05040001),  # an upload segment with no upload under way
])
def test_refused_accesses_abort_with_cia_301s_code(server: SdoServer, request_hex: str, code: int) -> None:
    answer = server.handle(bytes.fromhex(request_hex))
    assert answer is not None and answer[0] == 0x80
    assert int.from_bytes(answer[4:8], "little") == code
    assert answer[1:4] == bytes.fromhex(request_hex)[1:4]  # the abort names the object


def test_segmented_upload_of_the_device_name(server: SdoServer) -> None:
    name = b"difftrack emulated CiA 402 drive"  # 32 bytes
    # 0x41: scs 2, s, not expedited; size 32 = 0x20.
    assert ask(server, "4008100000000000") == "4108100020000000"
    got = b""
    # 32 = 4 x 7 + 4: four full segments (toggle 0, 1, 0, 1; n = 0, c = 0), then t = 0, n = 3, c = 1: 0x07.
    for i, command in enumerate((0x00, 0x10, 0x00, 0x10, 0x07)):
        answer = server.handle(bytes([0x60 | (0x10 if i % 2 else 0)]) + bytes(7))
        assert answer is not None and answer[0] == command
        got += answer[1:8 - ((command >> 1) & 7)]
    assert got == name


def test_a_segment_asked_with_the_wrong_toggle_aborts(server: SdoServer) -> None:
    ask(server, "4008100000000000")
    answer = server.handle(bytes([0x70]) + bytes(7))  # t = 1 where 0 is due
    assert answer is not None and answer.hex() == "8008100000000305"


def test_segmented_download(server: SdoServer) -> None:
    # 0x21: ccs 1, s (not expedited), size 2; then one segment t = 0, n = 5 (0x0A), c = 1: 0x0B.
    assert ask(server, "2117100002000000") == "6017100000000000"
    assert ask(server, "0bf401000000000000"[:16]) == "2000000000000000"  # scs 1, t = 0
    assert server.store.get(0x1017) == 500  # 0x01F4


def test_a_segmented_download_of_the_wrong_size_aborts(server: SdoServer) -> None:
    ask(server, "2117100004000000")  # announces 4 bytes for a 2-byte object ...
    answer = server.handle(bytes.fromhex("0bf4010000000000"))  # ... and sends 2
    assert answer is not None and int.from_bytes(answer[4:8], "little") == 0x06070010


def test_the_clients_abort_gets_no_answer_and_ends_the_transfer(server: SdoServer) -> None:
    ask(server, "4008100000000000")
    assert server.handle(bytes.fromhex("8008100000000405")) is None
    answer = server.handle(bytes([0x60]) + bytes(7))
    assert answer is not None and answer[0] == 0x80 and server.aborts_received == 1
