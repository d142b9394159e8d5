"""Who may end a stream: end-of-stream messages signed with the run's key (issue 17).

One unauthenticated Zenoh put of an end-of-stream on ``.../sim/imu`` used to end every stage
downstream, and the run reported no failure. Every end-of-stream a node (or its runner, on a
dead node's behalf) sends now carries a tag, the first 16 bytes of
``HMAC-SHA256(run key, "<zenoh key>|<incarnation>")`` (RFC 2104); a consumer whose publisher
is run by the same runner accepts an end-of-stream only with the right tag, and counts and
warns about any other (``forged_eos``). The run key is a random 256-bit secret the runner hands
its nodes in their configuration (never published, never written to the run folder).

What it does not do: a tag, once sent, is seen by anyone who can read the key; it ends only
the stream (key and incarnation) it was made for, which is already ending. Data messages are
not signed: keeping outsiders from reading or injecting data is the transport's job (Zenoh
authentication and access control, issue 14).
"""

from __future__ import annotations

import hashlib
import hmac
import secrets

TAG_BYTES = 16


def new_run_key() -> str:
    """A fresh run key, hex (256 bits from the OS's CSPRNG)."""
    return secrets.token_hex(32)


def eos_tag(run_key: str, key: str, incarnation: int) -> bytes:
    """The tag of the end-of-stream of ``key`` sent by its publisher's ``incarnation``."""
    if not run_key:
        return b""
    msg = f"{key}|{incarnation}".encode()
    return hmac.new(bytes.fromhex(run_key), msg, hashlib.sha256).digest()[:TAG_BYTES]


def eos_is_genuine(run_key: str, key: str, incarnation: int, tag: bytes) -> bool:
    """True when ``tag`` is the one :func:`eos_tag` gives (compared in constant time)."""
    return hmac.compare_digest(eos_tag(run_key, key, incarnation), bytes(tag))
