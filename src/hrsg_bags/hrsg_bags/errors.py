"""The error every hrsg_bags function raises for a bag it cannot write, read or recover."""
from __future__ import annotations

import re
from pathlib import Path

#: The command that rebuilds a bag whose writer died or whose file was cut short.
RECOVER_COMMAND = "python -m hrsg_bags recover"


class BagError(RuntimeError):
    """A bag cannot be written, read or recovered.

    The text is one line (line breaks of the message are folded) naming the file and the fault.
    """

    def __init__(self, message: str) -> None:
        super().__init__(re.sub(r"\s*\n\s*", " ", str(message)).strip())


def recover_hint(bag_dir: str | Path, *, force: bool = False) -> str:
    """``run `python -m hrsg_bags recover DIR` ...``: the advice for a bag cut short."""
    flag = " --force" if force else ""
    return (f"run `{RECOVER_COMMAND} {bag_dir}{flag}` to keep every message up to the last "
            "complete chunk")


def describe(exc: BaseException) -> str:
    """``Type: text`` of an exception on one line (``Type`` alone if it has no text)."""
    text = re.sub(r"\s+", " ", str(exc)).strip()
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__
