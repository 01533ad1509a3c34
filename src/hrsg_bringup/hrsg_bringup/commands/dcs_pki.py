"""``hrsg dcs-pki init DIR``: certificates, keys, trust lists and a user for the OPC UA link.

Makes the layout of :mod:`hrsg_dcs_gateway.security` with :func:`hrsg_virtual_dcs.pki.init_pki`
(self-signed, for the virtual DCS and tests; for a real DCS see docs/dcs.md, trust setup).
Prints the paths, never the passwords. Exit 2 with one line, nothing written, if DIR already
holds a PKI (unless ``--force``), is a file or not writable, or a user name is empty or has
characters other than [A-Za-z0-9_.@-].
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hrsg_core.config import ConfigError
from hrsg_dcs_gateway.security import Pki

COMMAND = "dcs-pki"
HELP = "create the OPC UA certificates, trust lists and gateway credentials (hrsg dcs-pki init DIR)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("action", choices=("init",), help="init: create a new PKI")
    p.add_argument("dir", type=Path, help="PKI directory")
    p.add_argument("--user", default="hrsg-gateway",
                   help="OPC UA user name of the gateway (role gateway)")
    p.add_argument("--readonly-user", default="hrsg-viewer",
                   help="OPC UA user name with read-only access (role read-only)")
    p.add_argument("--force", action="store_true", help="replace an existing PKI")


def main(args: argparse.Namespace) -> int:
    from hrsg_virtual_dcs.pki import init_pki, readonly_credentials  # lazy: asyncua

    try:
        root = init_pki(args.dir, user=args.user, force=args.force,
                        readonly_user=args.readonly_user)
    except ConfigError as exc:
        print(f"hrsg dcs-pki: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"hrsg dcs-pki: error: cannot write the PKI in {args.dir}: {exc}", file=sys.stderr)
        return 2
    s, c = Pki(root, "server"), Pki(root, "client")
    print(f"hrsg dcs-pki: server certificate {s.cert}, key {s.key}, trusted clients {s.trusted}, "
          f"users {s.users}")
    print(f"hrsg dcs-pki: gateway certificate {c.cert}, key {c.key}, pinned server certificate "
          f"{c.pinned_server_cert}, credentials {c.credentials} (mode 0600; user {args.user})")
    print(f"hrsg dcs-pki: read-only user {args.readonly_user}: credentials "
          f"{readonly_credentials(c)} (mode 0600)")
    return 0
