"""MAVLink 2 message signing: the key file and the acceptance policy.

Key file format: either exactly 32 raw bytes, or 64 hexadecimal digits as
text (surrounding whitespace and a trailing newline allowed). MAVProxy's
``signing key PASSPHRASE`` uses SHA-256(passphrase) as the key, so
``printf %s PASSPHRASE | sha256sum | cut -c1-64 > key.hex`` makes a file for
the same key (:func:`key_from_passphrase` computes it). An all-zero key is
refused: in SETUP_SIGNING it means "signing off".

Policy when signing is on: every incoming packet must carry a valid
signature from a stream whose timestamps only increase (replays are
refused); unsigned RADIO_STATUS and RADIO (from telemetry radios, which
cannot sign) are the only exceptions. SETUP_SIGNING is never honoured: the
key comes only from the file. Outgoing packets are all signed.

pymavlink's signature check (``MAVLink.check_signature``, 2.4.50) records a
packet's timestamp for its stream *before* checking the signature, so one
forged packet with a far-future timestamp would lock a genuine ground
station out. :func:`install_signing` replaces it, on that MAVLink object
only, with a check that verifies the signature first.
"""

from __future__ import annotations

import hashlib
import hmac
import string
import struct
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import all as mavlink2  # type: ignore[import-untyped]

from link.errors import LinkError

KEY_LEN = 32
EPOCH_2015_UNIX_S = 1420070400
NEW_STREAM_WINDOW = 6_000_000  # 60 s in 10 us units (MAVLink signing spec)
UNSIGNED_OK = frozenset({mavlink2.MAVLINK_MSG_ID_RADIO_STATUS, mavlink2.MAVLINK_MSG_ID_RADIO})


class SigningKeyError(LinkError, ValueError):
    """The signing key file is missing or malformed."""


def load_signing_key(path: str | Path) -> bytes:
    """Read a 32-byte key from ``path`` (32 raw bytes or 64 hex digits).

    Raises
    ------
    SigningKeyError
        When the file cannot be read, has another format, or is all zero.
    """
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"signing key {path}: {exc.strerror or exc}") from exc
    if len(data) == KEY_LEN:
        key = data
    else:
        text = data.strip()
        if len(text) != 2 * KEY_LEN or any(chr(c) not in string.hexdigits for c in text):
            raise SigningKeyError(f"signing key {path}: expected 32 raw bytes or 64 hex digits, "
                                  f"got {len(data)} bytes")
        key = bytes.fromhex(text.decode("ascii"))
    if not any(key):
        raise SigningKeyError(f"signing key {path}: an all-zero key means signing off")
    return key


def key_from_passphrase(passphrase: str) -> bytes:
    """MAVProxy's key for ``signing key PASSPHRASE``: SHA-256 of the ASCII text."""
    return hashlib.sha256(passphrase.encode("ascii")).digest()


def signing_timestamp(unix_s: float) -> int:
    """Signing timestamp (10 us units since 2015-01-01 UTC) of a Unix time."""
    return int(max(unix_s - EPOCH_2015_UNIX_S, 0.0) * 100_000)


def _accept_unsigned(mav: Any, msg_id: int) -> bool:
    return msg_id in UNSIGNED_OK


def install_signing(mav: Any, key: bytes, *, initial_timestamp: int, link_id: int = 0) -> None:
    """Turn signing on for pymavlink ``MAVLink`` object ``mav``.

    Parameters
    ----------
    mav
        The endpoint's MAVLink object; its ``signing`` counters
        (``goodsig_count``, ``badsig_count``, ``reject_count``, ...) keep
        counting as pymavlink defines them.
    key
        32-byte secret.
    initial_timestamp
        Outgoing timestamp to start from (:func:`signing_timestamp` of now).
    link_id
        Our link id in outgoing signatures.
    """
    if len(key) != KEY_LEN:
        raise SigningKeyError("a signing key has 32 bytes")
    signing = mav.signing
    signing.secret_key = bytes(key)
    signing.sign_outgoing = True
    signing.allow_unsigned_callback = _accept_unsigned
    signing.link_id = link_id
    signing.timestamp = initial_timestamp
    unpack_ts = struct.Struct("<IH").unpack

    def check_signature(msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        # The signature covers everything before it, timestamp included, so
        # checking it first means only the key holder can move a stream on.
        digest = hashlib.sha256(signing.secret_key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
            return False
        low, high = unpack_ts(bytes(msgbuf[-12:-6]))
        timestamp = low + (high << 32)
        stream = (msgbuf[-13], src_system, src_component)
        last = signing.stream_timestamps.get(stream)
        if last is not None and timestamp <= last:
            return False  # replay or reordering: timestamps must increase
        if last is None and timestamp + NEW_STREAM_WINDOW < signing.timestamp:
            return False  # a new stream more than a minute in the past
        signing.stream_timestamps[stream] = timestamp
        signing.timestamp = max(signing.timestamp, timestamp)
        return True

    mav.check_signature = check_signature


def advance_timestamp(mav: Any, unix_s: float) -> None:
    """Keep the outgoing timestamp no older than the clock.

    pymavlink only adds 1 per packet sent, so without this the timestamp
    falls behind real time and a ground station that connects later would
    see a stream more than a minute old and drop it.
    """
    signing = mav.signing
    if signing.secret_key is not None:
        signing.timestamp = max(signing.timestamp, signing_timestamp(unix_s))
