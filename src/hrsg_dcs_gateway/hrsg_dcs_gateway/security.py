"""Where the OPC UA security material lives, and how credentials are read (no I/O on import).

``hrsg dcs-pki init DIR`` (hrsg_virtual_dcs.pki) writes::

    DIR/server/cert.der, key.pem     the DCS server's application certificate and key
    DIR/server/trusted/*.der         client certificates the server trusts
    DIR/server/users.json            user name -> PBKDF2-SHA256 salt, hash (no clear text)
    DIR/client/cert.der, key.pem     the gateway's application certificate and key
    DIR/client/trusted/server.der    the server certificate the gateway pins
    DIR/client/credentials           "user\\npassword" (mode 0600)

Credentials come from ``$HRSG_OPCUA_USER`` / ``$HRSG_OPCUA_PASSWORD`` when both are set, else
from the credentials file; never from the command line, never logged; only one of the two
variables set is an error. :func:`secret_mode_problems` names a key or credentials file that
group or others can read (and a client directory they can write).
"""
from __future__ import annotations

import os
import stat
from pathlib import Path
from urllib.parse import urlsplit

from hrsg_core.config import ConfigError

SERVER_URI = "urn:hrsg-ftc:virtual-dcs:server"
CLIENT_URI = "urn:hrsg-ftc:gateway:client"
ENV_USER = "HRSG_OPCUA_USER"
ENV_PASSWORD = "HRSG_OPCUA_PASSWORD"
#: Host names an endpoint bound or reached on loopback only may name.
LOOPBACK_HOSTS: tuple[str, ...] = ("127.0.0.1", "localhost")


def check_endpoint(url: str, *, loopback: bool = False, option: str = "--endpoint") -> None:
    """ConfigError (naming ``option``) unless ``url`` is ``opc.tcp://HOST:PORT[/path]`` with a
    port in 1..65535 and, with ``loopback``, HOST one of :data:`LOOPBACK_HOSTS`."""
    example = "127.0.0.1:4840/hrsg/"
    allowed = (f"must be opc.tcp://127.0.0.1:PORT/PATH (loopback, e.g. opc.tcp://{example})"
               if loopback else f"must be opc.tcp://HOST:PORT/PATH (e.g. opc.tcp://{example})")
    if not url.startswith("opc.tcp://"):
        raise ConfigError(option, url, allowed)
    try:
        parts = urlsplit(url)
        port = parts.port
    except ValueError:
        raise ConfigError(option, url, f"{allowed}; the port must be 1..65535") from None
    if not parts.hostname or port is None or not 1 <= port <= 65535:
        raise ConfigError(option, url, f"{allowed}; host and port 1..65535 are required")
    if loopback and parts.hostname not in LOOPBACK_HOSTS:
        raise ConfigError(option, url, allowed)


class Pki:
    """The file layout of one side (``server`` or ``client``) under a PKI directory."""

    def __init__(self, root: str | Path, side: str) -> None:
        self.root, self.side = Path(root), side
        d = self.root / side
        self.cert, self.key, self.trusted = d / "cert.der", d / "key.pem", d / "trusted"
        self.users, self.credentials = d / "users.json", d / "credentials"
        self.pinned_server_cert = self.trusted / "server.der"

    def require(self, *paths: Path) -> None:
        """ConfigError naming the first missing file (and the command that makes it)."""
        for p in paths:
            if not p.exists():
                raise ConfigError(p, "(file)", f"missing; create the PKI with `hrsg dcs-pki init "
                                               f"{self.root}` or copy the {self.side} files there")


def read_credentials(pki: Pki | None) -> tuple[str, str]:
    """(user, password) from the environment or ``pki.credentials`` (module docstring)."""
    user, pwd = os.environ.get(ENV_USER), os.environ.get(ENV_PASSWORD)
    if user and pwd:
        return user, pwd
    if user or pwd:
        have, lack = (ENV_USER, ENV_PASSWORD) if user else (ENV_PASSWORD, ENV_USER)
        raise ConfigError(f"${have}", "(environment)", f"set without ${lack}: set both, or "
                          "neither to use client/credentials of --pki")
    if pki is None:
        raise ConfigError(f"${ENV_USER}/${ENV_PASSWORD}", "(environment)",
                          "not set and no --pki directory with client/credentials")
    pki.require(pki.credentials)
    lines = pki.credentials.read_text(encoding="utf-8").splitlines()
    if len(lines) < 2 or not lines[0].strip() or not lines[1]:
        raise ConfigError(pki.credentials, "(file)", "must hold the user name on line 1 and the "
                                                     "password on line 2")
    return lines[0].strip(), lines[1]


def uses_credentials_file() -> bool:
    """True when :func:`read_credentials` reads the file (the environment does not hold both)."""
    return not (os.environ.get(ENV_USER) and os.environ.get(ENV_PASSWORD))


def secret_mode_problems(pki: Pki) -> list[str]:
    """One text per secret that others than the owner may read (the client key, the
    credentials file when it is used) or a client directory they may write; [] when all are
    private (0600 files, no group/other write on the directory). Missing files are skipped."""
    problems: list[str] = []
    files = [pki.key] + ([pki.credentials] if uses_credentials_file() else [])
    for f in files:
        try:
            mode = stat.S_IMODE(f.stat().st_mode)
        except OSError:
            continue
        if mode & 0o077:
            problems.append(f"{f} has mode {mode:04o} (group/others may read it; chmod 600 {f})")
    d = pki.cert.parent
    try:
        dmode = stat.S_IMODE(d.stat().st_mode)
    except OSError:
        return problems
    if dmode & 0o022:
        problems.append(f"{d} has mode {dmode:04o} (group/others may replace its files; "
                        f"chmod go-w {d})")
    return problems
