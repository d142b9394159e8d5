"""imuflow.io.mavlink.link: what can be checked without a peer (the live link itself is tested
against the emulator process in test_emulator.py).

Reference for the signing key: MAVProxy's ``signing setup`` hashes a passphrase with SHA-256.
"""

from __future__ import annotations

import hashlib

import pytest

from imuflow.io import mavlink as mv


def test_signing_key_forms():
    assert mv.signing_key("00" * 32) == bytes(32)
    assert mv.signing_key("my passphrase") == hashlib.sha256(b"my passphrase").digest()
    assert mv.signing_key(bytes(range(32))) == bytes(range(32))
    with pytest.raises(ValueError):
        mv.signing_key(b"short")


def test_missing_serial_device_is_a_clear_error_not_a_traceback():
    with pytest.raises(mv.LinkError, match="does not exist") as e:
        mv.MavlinkLink("/dev/ttyIMUFLOW_NOT_THERE", baud=57600)
    assert "/dev/ttyIMUFLOW_NOT_THERE" in str(e.value) and "udpin:" in str(e.value)
    with pytest.raises(mv.LinkError, match="HOST:PORT"):
        mv.MavlinkLink("udpin:14550")


def test_a_log_file_is_refused_as_a_link(tmp_path):
    path = tmp_path / "flight.tlog"
    path.write_bytes(b"")
    with pytest.raises(mv.LinkError, match="is a file, not a live link"):
        mv.MavlinkLink(str(path))
    with pytest.raises(mv.LinkError, match="unsupported MAVLink link"):
        mv.MavlinkLink("udp:127.0.0.1:14550")
