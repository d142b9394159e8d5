"""MAVLink 2 packet signing that one forged packet cannot lock out: the key, the check, counts.

The signature of a MAVLink 2 packet is the first 48 bits of
``SHA-256(secret_key + header + payload + CRC + link_id + timestamp)``; a receiver keeps, per
stream ``(link_id, system, component)``, the newest timestamp it accepted and refuses a packet
whose timestamp is not newer (replay protection), and a new stream more than a minute older
than its own clock (mavlink.io/en/guide/message_signing.html, "Accepting Signed Packets").

pymavlink 2.4.50's ``MAVLink.check_signature`` stores the packet's timestamp *before* it
compares the signature: one packet with a wrong signature and a far-future timestamp for the
vehicle's stream makes every genuine packet after it "old", and the link is locked out
silently. :func:`setup_signing` replaces that check on a connection with
:class:`SignatureCheck`, which verifies the signature first and lets only a genuine packet move
the stream's timestamp; it also says why a packet was refused (``forged``: the signature does
not match the key; ``replayed``: a genuine signature with a timestamp already seen) and which
system the latest forged packet named.
"""

from __future__ import annotations

import hashlib
import hmac
from typing import Callable, Iterable

from imuflow.io.mavlink.dialect import message_id

# a new stream may start at most a minute behind our clock (in the 10 us units of signing)
_NEW_STREAM_SLACK = 60 * 100_000


def signing_key(value: bytes | str) -> bytes:
    """The 32-byte MAVLink 2 signing key from bytes, 64 hex digits, or a passphrase.

    A passphrase is hashed with SHA-256, as MAVProxy's ``signing setup`` does.
    """
    if isinstance(value, (bytes, bytearray)):
        if len(value) != 32:
            raise ValueError(f"a signing key given as bytes must be 32 bytes long, got {len(value)}")
        return bytes(value)
    if not isinstance(value, str) or not value:
        raise ValueError("signing key must be 32 bytes, 64 hex digits or a non-empty passphrase")
    if len(value) == 64:
        try:
            return bytes.fromhex(value)
        except ValueError:
            pass
    return hashlib.sha256(value.encode("utf-8")).digest()


class SignatureCheck:
    """The signature check of one pymavlink ``MAVLink`` parser, signature before timestamp.

    Called by pymavlink's ``decode`` as ``check_signature(msgbuf, srcSystem, srcComponent)``
    for every signed packet; True accepts it. pymavlink still counts each refusal in
    ``signing.badsig_count``; this object says which kind it was.

    Attributes
    ----------
    forged : packets whose signature does not match the key (they change no state)
    replayed : packets with a genuine signature and a timestamp not newer than their
        stream's (or a new stream more than a minute behind our clock)
    last_forged_source : (system id, component id) the latest forged packet named
    """

    def __init__(self, mav):
        self.mav = mav
        self.forged = 0
        self.replayed = 0
        self.last_forged_source: tuple[int, int] | None = None

    def __call__(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        sg = self.mav.signing
        sig = hashlib.sha256(sg.secret_key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(sig, bytes(msgbuf[-6:])):
            self.forged += 1
            self.last_forged_source = (src_system, src_component)
            return False
        tlow, thigh = self.mav.mav_sign_unpacker.unpack(msgbuf[-12:-6])
        timestamp = tlow + (thigh << 32)
        stream = (msgbuf[-13], src_system, src_component)
        last = sg.stream_timestamps.get(stream)
        if (timestamp <= last) if last is not None else \
                (timestamp + _NEW_STREAM_SLACK < sg.timestamp):
            self.replayed += 1
            return False
        sg.stream_timestamps[stream] = timestamp
        # we sign what we send with at least the newest genuine time we have seen
        sg.timestamp = max(sg.timestamp, timestamp)
        return True


def setup_signing(conn, key: bytes | str, allow_unsigned: Iterable[str] = ()) -> SignatureCheck:
    """Sign what ``conn`` (a pymavlink ``mavutil`` connection) sends and verify what it
    receives with :class:`SignatureCheck`; unsigned packets are refused except the message
    types named in ``allow_unsigned``. Returns the check (its counts)."""
    allowed = {message_id(n) for n in allow_unsigned}
    accept_unsigned: Callable = lambda mav, msg_id: msg_id in allowed  # noqa: E731
    conn.setup_signing(signing_key(key), sign_outgoing=True,
                       allow_unsigned_callback=accept_unsigned)
    check = SignatureCheck(conn.mav)
    # an instance attribute wins over the class's method that pymavlink's decode calls
    conn.mav.check_signature = check
    return check
