"""A small certificate authority and per-host certificates for Zenoh's mutual TLS, and the
passwords of its user/password authentication (``imuflow certs``; docs/DEPLOY.md).

In the folder: ``ca.pem`` and ``ca.key`` (the authority, ECDSA P-256, its key kept on the
machine that makes certificates, never copied to a host), per host ``<host>.pem`` (CN = the
host's name, which the routers' access control matches; subject alternative names: the host's
name and the addresses or DNS names given, which the connecting side checks), ``<host>.key``
and ``<host>.password``, and ``users.txt``, the password dictionary the routers check
(``user:password`` a line). Keys and passwords are written mode 0600. Run again with more hosts
to add them (a fleet's new vehicle): the authority found in the folder signs them and
``users.txt`` gains their lines.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
import secrets
from pathlib import Path


def _write(path: Path, data: bytes, private: bool) -> None:
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if private else 0o644)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    tmp.replace(path)


def _names(host: str, names: list[str]):
    from cryptography import x509

    out, seen = [], set()
    for n in [host, *names]:
        if n in seen:
            continue
        seen.add(n)
        try:
            out.append(x509.IPAddress(ipaddress.ip_address(n)))
        except ValueError:
            out.append(x509.DNSName(n))
    return out


def make(folder: str | Path, hosts: dict[str, list[str]], days: int = 825) -> list[Path]:
    """Make (or reuse) the authority in ``folder`` and a certificate, key and password for
    each host (name -> its addresses / DNS names); returns the files written."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    now = dt.datetime.now(dt.timezone.utc)
    written = []
    ca_pem, ca_key_path = folder / "ca.pem", folder / "ca.key"
    pem = serialization.Encoding.PEM
    pkcs8 = serialization.PrivateFormat.PKCS8
    plain = serialization.NoEncryption()
    if ca_pem.exists() and ca_key_path.exists():
        ca_cert = x509.load_pem_x509_certificate(ca_pem.read_bytes())
        ca_key = serialization.load_pem_private_key(ca_key_path.read_bytes(), None)
    else:
        ca_key = ec.generate_private_key(ec.SECP256R1())
        name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "imuflow CA"),
                          x509.NameAttribute(NameOID.ORGANIZATION_NAME, "imuflow")])
        ca_cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name)
                   .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
                   .not_valid_before(now - dt.timedelta(minutes=5))
                   .not_valid_after(now + dt.timedelta(days=days * 2))
                   .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
                   .add_extension(x509.KeyUsage(False, False, False, False, False, True, True,
                                                False, False), critical=True)
                   .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()),
                                  critical=False)
                   .sign(ca_key, hashes.SHA256()))
        _write(ca_key_path, ca_key.private_bytes(pem, pkcs8, plain), private=True)
        _write(ca_pem, ca_cert.public_bytes(pem), private=False)
        written += [ca_pem, ca_key_path]
    users_path = folder / "users.txt"
    users = {}
    if users_path.exists():
        for line in users_path.read_text().splitlines():
            user, sep, pw = line.partition(":")
            if sep:
                users[user] = pw
    for host, names in hosts.items():
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (x509.CertificateBuilder()
                .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, host)]))
                .issuer_name(ca_cert.subject).public_key(key.public_key())
                .serial_number(x509.random_serial_number())
                .not_valid_before(now - dt.timedelta(minutes=5))
                .not_valid_after(now + dt.timedelta(days=days))
                .add_extension(x509.SubjectAlternativeName(_names(host, names)), critical=False)
                .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
                .add_extension(x509.KeyUsage(True, False, True, False, False, False, False,
                                             False, False), critical=True)
                .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                      ExtendedKeyUsageOID.CLIENT_AUTH]),
                               critical=False)
                .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(
                    ca_key.public_key()), critical=False)
                .sign(ca_key, hashes.SHA256()))
        files = {folder / f"{host}.pem": (cert.public_bytes(pem), False),
                 folder / f"{host}.key": (key.private_bytes(pem, pkcs8, plain), True)}
        password = secrets.token_urlsafe(24)
        users[host] = password
        files[folder / f"{host}.password"] = (password.encode() + b"\n", True)
        for path, (data, private) in files.items():
            _write(path, data, private)
            written.append(path)
    _write(users_path, "".join(f"{u}:{p}\n" for u, p in users.items()).encode(), private=True)
    written.append(users_path)
    return written
