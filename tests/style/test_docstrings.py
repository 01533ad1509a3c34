"""Module docstrings state the contract in a few lines; rationale lives in docs/method-notes.md.

Every module under src/ has a module docstring of at most :data:`MAX_LINES` lines (counted as
``ast.get_docstring(module, clean=False).count("\\n") + 1``). Every offender is reported as
``file: N lines``.
"""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src"

#: The most lines a module docstring may have (DEVELOPERS.md: "a few lines").
MAX_LINES = 25


def docstring_lines(path: Path) -> int:
    """Lines of the module docstring of ``path`` (0 without one)."""
    doc = ast.get_docstring(ast.parse(path.read_text(), str(path)), clean=False)
    return 0 if doc is None else doc.count("\n") + 1


def offenders(root: Path = SRC, limit: int = MAX_LINES) -> list[str]:
    """``file: N lines`` of every module under ``root`` whose docstring is longer than ``limit``."""
    out = []
    for path in sorted(root.rglob("*.py")):
        n = docstring_lines(path)
        if n > limit:
            out.append(f"{path.relative_to(root.parent)}: {n} lines")
    return out


def test_docstring_lines_counts_the_module_docstring(tmp_path: Path) -> None:
    (tmp_path / "a.py").write_text('"""One.\n\nTwo.\nThree.\n"""\nx = 1\n')
    (tmp_path / "b.py").write_text('x = 1\n"""Not a docstring."""\n')
    (tmp_path / "c.py").write_text('"""One line."""\n')
    assert docstring_lines(tmp_path / "a.py") == 5
    assert docstring_lines(tmp_path / "b.py") == 0
    assert docstring_lines(tmp_path / "c.py") == 1
    assert offenders(tmp_path, limit=4) == [f"{tmp_path.name}/a.py: 5 lines"]


def test_module_docstrings_are_short() -> None:
    found = offenders()
    assert not found, (f"{len(found)} module docstrings over {MAX_LINES} lines (rationale goes to "
                       "docs/method-notes.md):\n" + "\n".join(found))
