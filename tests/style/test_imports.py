"""Imports sit at module top; one inside a function says why, on its own line.

An import inside a function body (at any depth) must carry a reason comment from a fixed
vocabulary on one of its lines:

* ``# lazy: <dep>`` — an optional heavy dependency (or a ROS one a command must not load to print
  ``--help`` or refuse bad input), ``<dep>`` one of :data:`LAZY_DEPS`; ``startup`` is an hrsg
  module kept off what ``hrsg --help`` loads (cli.py imports every command module);
* ``# cycle: <text>`` — a real import cycle, the text naming the modules of the cycle.

Every offender is reported as ``file:line: statement``.
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src"

#: The heavy or start-up-critical dependencies a function may import lazily.
LAZY_DEPS: frozenset[str] = frozenset({
    "torch", "dask", "asyncua", "foxglove", "matplotlib", "rclpy", "scipy", "pyarrow", "startup",
    "cryptography",
})

_REASON = re.compile(r"#\s*(?:lazy:\s*(?P<dep>[a-z_]+)\b|cycle:\s*\S)")


def _has_reason(lines: list[str], node: ast.stmt) -> bool:
    last = node.end_lineno or node.lineno
    for text in lines[node.lineno - 1:last]:
        match = _REASON.search(text)
        if match and (match.group("dep") is None or match.group("dep") in LAZY_DEPS):
            return True
    return False


def function_imports(path: Path) -> list[tuple[int, str, bool]]:
    """Each import inside a function body of ``path``: (line, first source line, has a reason)."""
    source = path.read_text()
    lines = source.splitlines()
    seen: dict[int, tuple[int, str, bool]] = {}
    for func in ast.walk(ast.parse(source, str(path))):
        if not isinstance(func, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        for node in ast.walk(func):
            if isinstance(node, ast.Import | ast.ImportFrom):
                seen[node.lineno] = (node.lineno, lines[node.lineno - 1].strip(),
                                     _has_reason(lines, node))
    return [seen[k] for k in sorted(seen)]


def offenders(root: Path = SRC) -> list[str]:
    """``file:line: statement`` of every import inside a function without a reason comment."""
    out = []
    for path in sorted(root.rglob("*.py")):
        for line, text, ok in function_imports(path):
            if not ok:
                out.append(f"{path.relative_to(ROOT)}:{line}: {text}")
    return out


def test_reason_check_accepts_only_the_vocabulary(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text(
        "def f():\n"
        "    import torch  # lazy: torch\n"
        "    import json\n"
        "    import numpy  # lazy: numpy\n"
        "    from a import (  # cycle: a -> b -> a\n"
        "        b,\n"
        "    )\n"
        "    from c import (\n"
        "        d,  # lazy: dask\n"
        "    )\n"
        "    import os  # needed here\n")
    got = [(line, ok) for line, _text, ok in function_imports(probe)]
    assert got == [(2, True), (3, False), (4, False), (5, True), (8, True), (11, False)]


def test_no_import_inside_a_function_without_a_reason() -> None:
    found = offenders()
    assert not found, (f"{len(found)} import(s) inside a function without a reason comment "
                         f"(# lazy: <{'|'.join(sorted(LAZY_DEPS))}> or # cycle: <which>):\n"
                         + "\n".join(found))
