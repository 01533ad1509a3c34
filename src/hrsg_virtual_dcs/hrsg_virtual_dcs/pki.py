"""``hrsg dcs-pki init DIR``: application certificates, keys, trust lists and a user (synthetic).

Self-signed RSA-2048 application certificates (asyncua's cert_gen, SHA-256, SubjectAltName URI
+ localhost, this host's name + 127.0.0.1, valid ``days``) for the virtual DCS server and for
the gateway client;
each side's ``trusted/`` holds the other's certificate (the client's copy is the pinned server
certificate). The user's password is random (``secrets``), stored in clear only in the client's
credentials file (0600) and as PBKDF2-SHA256 in the server's users.json. Layout:
:mod:`hrsg_dcs_gateway.security`.
"""
from __future__ import annotations

import base64
import hashlib
import hmac
import ipaddress
import json
import os
import secrets
import socket
from pathlib import Path

from asyncua.crypto import cert_gen
from cryptography import x509
from cryptography.hazmat.primitives.serialization import Encoding
from cryptography.x509.oid import ExtendedKeyUsageOID

from hrsg_core.config import ConfigError
from hrsg_dcs_gateway.security import CLIENT_URI, SERVER_URI, Pki

PBKDF2_ROUNDS = 100_000
DEFAULT_USER = "hrsg-gateway"


def make_app_cert(pki: Pki, common_name: str, uri: str, server: bool, days: int = 365) -> bytes:
    """Write ``pki.cert`` (DER) and ``pki.key`` (PEM, 0600); returns the certificate DER."""
    key = cert_gen.generate_private_key()
    hosts = sorted({"localhost", socket.gethostname()})
    sans: list[x509.GeneralName] = [x509.UniformResourceIdentifier(uri),
                                    *(x509.DNSName(h) for h in hosts),
                                    x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]
    usage = [ExtendedKeyUsageOID.SERVER_AUTH if server else ExtendedKeyUsageOID.CLIENT_AUTH]
    cert = cert_gen.generate_self_signed_app_certificate(
        key, common_name, {"organizationName": "hrsg-ftc (synthetic test PKI)"}, sans, usage,
        days=days)
    pki.trusted.mkdir(parents=True, exist_ok=True)
    der = cert.public_bytes(Encoding.DER)
    pki.cert.write_bytes(der)
    pki.key.write_bytes(cert_gen.dump_private_key_as_pem(key))
    os.chmod(pki.key, 0o600)
    return der


def hash_password(password: str, salt: bytes | None = None) -> dict[str, str]:
    """PBKDF2-SHA256 record ``{"salt": b64, "hash": b64, "rounds": n}``."""
    salt = salt if salt is not None else secrets.token_bytes(16)
    digest = hashlib.pbkdf2_hmac("sha256", password.encode(), salt, PBKDF2_ROUNDS)
    return {"salt": base64.b64encode(salt).decode(), "hash": base64.b64encode(digest).decode(),
            "rounds": str(PBKDF2_ROUNDS)}


def check_password(record: dict[str, str], password: str) -> bool:
    """Constant-time comparison of ``password`` against a :func:`hash_password` record."""
    salt = base64.b64decode(record["salt"])
    digest = hashlib.pbkdf2_hmac("sha256", password.encode(), salt, int(record["rounds"]))
    return hmac.compare_digest(digest, base64.b64decode(record["hash"]))


def init_pki(root: str | Path, user: str = DEFAULT_USER, force: bool = False) -> Path:
    """Create the whole PKI under ``root`` (module docstring); replace one only with ``force``."""
    root = Path(root)
    server, client = Pki(root, "server"), Pki(root, "client")
    if server.cert.exists() and not force:
        raise ConfigError(server.cert, "(file)", "exists; pass --force to replace the PKI")
    server_der = make_app_cert(server, "hrsg virtual DCS", SERVER_URI, server=True)
    client_der = make_app_cert(client, "hrsg gateway", CLIENT_URI, server=False)
    (server.trusted / "gateway.der").write_bytes(client_der)
    client.pinned_server_cert.write_bytes(server_der)
    password = secrets.token_urlsafe(24)
    server.users.write_text(json.dumps({user: hash_password(password)}, indent=1), encoding="utf-8")
    client.credentials.write_text(f"{user}\n{password}\n", encoding="utf-8")
    os.chmod(client.credentials, 0o600)
    return root
