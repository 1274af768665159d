"""MAVLink 2 message signing: reading a key and switching it on for a pymavlink codec.

A signed packet carries a link id, a 48-bit timestamp (10 us units since 2015-01-01 UTC) and
the first 6 bytes of SHA-256(key + packet); pymavlink checks the signature and refuses a
timestamp not newer than the last one of the same (link id, system, component) stream, so
replayed packets are refused too. With a key set, pymavlink refuses every unsigned packet.

`Codec` is pymavlink's codec with one fix: pymavlink records a stream's timestamp before it
compares the signature, so one forged packet with a timestamp far ahead would make every
genuine packet of that stream look replayed; `Codec` checks the signature first.
"""

from __future__ import annotations

import hashlib
import string
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

KEY_BYTES = 32
_SIGNING_EPOCH_UNIX_S = 1_420_070_400
"""2015-01-01 00:00:00 UTC, the origin of MAVLink signing timestamps."""


class Codec(mavlink.MAVLink):
    """pymavlink's MAVLink 2 codec whose signature check cannot be moved by forged packets."""

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        """True for a packet signed with this codec's key and newer than its stream's last."""
        key = self.signing.secret_key
        assert key is not None
        if hashlib.sha256(key + bytes(msgbuf[:-6])).digest()[:6] != bytes(msgbuf[-6:]):
            return False
        return bool(super().check_signature(msgbuf, srcSystem, srcComponent))


def parse_signing_key(value: str) -> bytes:
    """A 32-byte key from 64 hex digits, or from a file holding 64 hex digits (surrounding
    whitespace ignored) or exactly 32 raw bytes. `ValueError` names what is wrong."""
    text = value.strip()
    if len(text) == 2 * KEY_BYTES and all(c in string.hexdigits for c in text):
        return bytes.fromhex(text)
    path = Path(value).expanduser()
    if not path.is_file():
        raise ValueError(
            f"signing key {value!r} is neither {2 * KEY_BYTES} hex digits nor a readable file"
        )
    data = path.read_bytes()
    stripped = data.strip()
    if len(stripped) == 2 * KEY_BYTES and all(chr(c) in string.hexdigits for c in stripped):
        return bytes.fromhex(stripped.decode("ascii"))
    if len(data) == KEY_BYTES:
        return data
    raise ValueError(
        f"signing key file {str(path)!r} holds {len(data)} bytes: expected {2 * KEY_BYTES} hex "
        f"digits or {KEY_BYTES} raw bytes"
    )


def enable_signing(mav: mavlink.MAVLink, key: bytes, link_id: int = 0) -> None:
    """Sign every packet `mav` packs with `key` (32 bytes) and refuse unsigned ones it parses;
    the outgoing timestamp starts at the current time."""
    if len(key) != KEY_BYTES:
        raise ValueError(f"a MAVLink signing key has {KEY_BYTES} bytes, got {len(key)}")
    if not 0 <= link_id <= 255:
        raise ValueError(f"signing link_id must lie in 0..255, got {link_id}")
    mav.signing.secret_key = bytes(key)
    mav.signing.link_id = link_id
    mav.signing.sign_outgoing = True
    mav.signing.allow_unsigned_callback = None
    now_s = max(time.time(), _SIGNING_EPOCH_UNIX_S)
    mav.signing.timestamp = int((now_s - _SIGNING_EPOCH_UNIX_S) * 100_000)
