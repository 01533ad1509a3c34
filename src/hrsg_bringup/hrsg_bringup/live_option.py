"""``--live [HOST:]PORT``: the live view a command serves (docs/live.md).

:func:`add_live_argument` adds the option; :func:`live_address` checks it before anything
starts (one line, :class:`~hrsg_core.config.ConfigError`) and prints the one-line warning for a
host other than loopback. Used by ``hrsg run``, ``replay``, ``gateway``, ``dcs-sim`` and ``view``.
"""
from __future__ import annotations

import argparse
import sys
from typing import Any

from hrsg_live.address import check_port_free, exposure_warning, parse_live

LIVE_HELP = ("serve every topic and the derived channels read-only over the Foxglove WebSocket "
             "protocol (connect Foxglove to ws://HOST:PORT, docs/live.md; host default "
             "127.0.0.1; another host exposes plant data)")


def add_live_argument(p: argparse.ArgumentParser, default: str | None = None,
                      help: str = LIVE_HELP) -> None:
    """``--live [HOST:]PORT`` (off unless given, or ``default``): docs/live.md."""
    p.add_argument("--live", default=default, metavar="[HOST:]PORT", help=help)


def live_address(args: argparse.Namespace, prog: str) -> Any:
    """``--live`` checked (:func:`hrsg_live.address.parse_live`, the port free): the address or
    None; a host other than loopback prints the one-line exposure warning. Raises
    ConfigError."""
    if args.live is None:
        return None

    address = parse_live(args.live)
    warning = exposure_warning(address)
    if warning is not None:
        print(f"{prog}: {warning}", file=sys.stderr)
    check_port_free(address)
    return address
