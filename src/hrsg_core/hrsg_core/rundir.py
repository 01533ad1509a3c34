"""Writing a run directory atomically: everything goes to a temp dir, renamed into place at the end.

``--out DIR`` is only touched once all outputs exist: a failed run leaves no partial DIR. If DIR
already exists, its files of the same names are replaced (other files are left alone).
"""
from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def check_out_dir(out: Path) -> str | None:
    """A reason why ``out`` cannot be an output directory, or None if it can."""
    if out.exists() and not out.is_dir():
        return f"{out}: exists and is not a directory"
    parent = out.resolve().parent
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not os.access(probe, os.W_OK):
        return f"{out}: cannot create it ({probe} is not writable)"
    return None


def _merge_into(src: Path, dst: Path) -> None:
    for item in src.iterdir():
        target = dst / item.name
        if item.is_dir():
            if target.exists() and not target.is_dir():
                target.unlink()
            target.mkdir(exist_ok=True)
            _merge_into(item, target)
        else:
            if target.is_dir():
                shutil.rmtree(target)
            os.replace(item, target)


@contextmanager
def atomic_run_dir(out: str | Path) -> Iterator[Path]:
    """Yield a temp dir beside ``out``; on success move its contents to ``out``, else delete it."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)   # mkdtemp's 0700 would survive the rename
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if not out.exists():
        os.replace(tmp, out)
        return
    try:
        _merge_into(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
