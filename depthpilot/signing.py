"""MAVLink 2 message signing on the ground link (keys, and arming a pymavlink encoder/parser).

With a key, a parser accepts only correctly signed frames: unsigned, wrong-key, tampered and
replayed frames raise pymavlink's "Invalid signature" (robust parsing turns that into BAD_DATA,
which the endpoints drop). The ``allow_unsigned_callback`` is set to refuse everything: pymavlink
also consults it for frames whose signature *failed*, so any whitelist there (by message id)
would let forged frames of those ids in. Refusals are counted in ``signing.reject_count``, bad
signatures (wrong key, tampered, replayed) in ``signing.badsig_count``. The signature check
itself is replaced by one that verifies before it records the replay timestamp (see
:func:`_check_signature_first`).
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import time
import types
from pathlib import Path
from typing import Any

KEY_BYTES = 32
MAVLINK_EPOCH_S = 1_420_070_400  # 2015-01-01 00:00:00 UTC: signing timestamps count 10 us from here


class SigningKeyError(ValueError):
    """A key file is missing, unreadable or not 32 bytes."""


def write_key(path: Path, *, overwrite: bool = False) -> None:
    """Write a fresh random 32-byte key (mode 0600); refuses to replace a key unless told to."""
    if path.exists() and not overwrite:
        raise SigningKeyError(f"{path}: exists (a key is not replaced silently)")
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as fh:
        fh.write(secrets.token_bytes(KEY_BYTES))


def load_key(path: Path) -> bytes:
    """The 32-byte key in ``path``."""
    try:
        key = path.read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"{path}: {exc.strerror}") from None
    if len(key) != KEY_BYTES:
        raise SigningKeyError(f"{path}: a signing key is {KEY_BYTES} bytes, this file has {len(key)}")
    return key


def _check_signature_first(self: Any, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
    """pymavlink's check, in the safe order: the signature first, then the replay timestamp.

    pymavlink (2.4.x) records a stream's timestamp *before* it verifies the signature, so one
    forged frame with a timestamp far ahead poisons the stream and every genuine frame after it
    is rejected as "old" (a denial of service). Here a frame that fails the signature changes
    nothing.
    """
    sig = hashlib.sha256(self.signing.secret_key + bytes(msgbuf[:-6])).digest()[:6]
    if not hmac.compare_digest(sig, bytes(msgbuf[-6:])):
        return False
    link_id = msgbuf[-13]
    tlow, thigh = self.mav_sign_unpacker.unpack(msgbuf[-12:-6])
    timestamp = tlow + (thigh << 32)
    key = (link_id, src_system, src_component)
    last = self.signing.stream_timestamps.get(key)
    if last is not None and timestamp <= last:
        return False  # a replay (or reordering) of a frame already accepted
    if last is None and timestamp + 6_000_000 < self.signing.timestamp:
        return False  # a new stream more than a minute in the past
    self.signing.stream_timestamps[key] = timestamp
    self.signing.timestamp = max(self.signing.timestamp, timestamp)
    return True


def _refuse(mav: Any, msg_id: int) -> bool:
    del mav, msg_id
    return False


def enable_signing(mav: Any, key: bytes, *, link_id: int = 0) -> None:
    """Sign what ``mav`` sends and accept only correctly signed frames it parses.

    The outgoing timestamp starts at the wall clock (MAVLink 2 convention), so a restarted
    sender's frames are newer than anything it sent before and are not taken for replays.
    """
    signing = mav.signing
    signing.secret_key = key
    signing.sign_outgoing = True
    signing.link_id = link_id
    signing.timestamp = max(signing.timestamp, int((time.time() - MAVLINK_EPOCH_S) * 100_000))
    signing.allow_unsigned_callback = _refuse
    mav.check_signature = types.MethodType(_check_signature_first, mav)
