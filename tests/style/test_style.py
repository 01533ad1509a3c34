"""Lint and types as tests (as ros2/demos' test_flake8 / test_mypy): 0 findings over src/, dev/.

Configuration: pyproject.toml ([tool.ruff], [tool.mypy]).
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _run(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", *argv], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)


def test_ruff_lint_and_import_order() -> None:
    out = _run("ruff", "check", "--no-cache", "src", "dev", "tests")
    assert out.returncode == 0, out.stdout + out.stderr


@pytest.mark.slow
def test_mypy_src() -> None:
    out = _run("mypy", "--no-incremental", "--cache-dir", "/dev/null")
    assert out.returncode == 0, out.stdout + out.stderr
