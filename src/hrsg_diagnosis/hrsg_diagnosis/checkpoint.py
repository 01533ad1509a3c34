"""Checkpoint of a running diagnosis: the whole :class:`~hrsg_diagnosis.diagnoser.Diagnoser`
(windows, [phi, leak] RLS, isolation state, trend buckets) and the index of the last sample it
took, so a restarted node resumes its history (the trend and forecast need hours of it).

File format: a pickle of ``{"format", "version", "sample_index", "diagnoser"}``, written to a
temporary file beside ``path`` and renamed over it (a reader never sees half a file). Loading
unpickles only classes of hrsg_diagnosis, hrsg_core, hrsg_pinn, hrsg_plant_sim, numpy and a few
builtins and collections (anything else: :class:`CheckpointError`), and refuses a checkpoint
taken with another configuration, model, valve range or setpoint than the running one.
"""
from __future__ import annotations

import io
import os
import pickle
import tempfile
from pathlib import Path
from typing import Any

from hrsg_diagnosis.diagnoser import Diagnoser

FORMAT = "hrsg_diagnosis checkpoint"
VERSION = 3      # 2: a stiction estimator (config: stiction section); 3: the x2 tests (x2 section)
_ALLOWED_PREFIXES = ("hrsg_diagnosis.", "hrsg_core.", "hrsg_pinn.", "hrsg_plant_sim.", "numpy")
_ALLOWED_BUILTINS = {("builtins", n) for n in ("dict", "list", "tuple", "set", "frozenset",
                                                 "float", "int", "bool", "str", "complex",
                                                 "getattr")}
_ALLOWED_OTHER = {("collections", "deque"), ("collections", "OrderedDict"),
                  ("copyreg", "_reconstructor"), ("builtins", "object")}


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used (unreadable, foreign, or of another setup)."""


class _Unpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> Any:
        key = (module, name)
        if (module.startswith(_ALLOWED_PREFIXES) or module == "numpy"
                or key in _ALLOWED_BUILTINS or key in _ALLOWED_OTHER):
            return super().find_class(module, name)
        raise CheckpointError(f"refuses to load {module}.{name} (not a diagnosis class)")


def save(path: str | Path, diagnoser: Diagnoser, sample_index: int) -> None:
    """Write the checkpoint of ``diagnoser`` after sample ``sample_index`` to ``path``
    (atomically: temporary file in the same directory, then rename). Raises OSError."""
    target = Path(path)
    data = pickle.dumps({"format": FORMAT, "version": VERSION,
                         "sample_index": int(sample_index), "diagnoser": diagnoser},
                        protocol=pickle.HIGHEST_PROTOCOL)
    fd, tmp = tempfile.mkstemp(prefix=target.name + ".", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _differences(a: Diagnoser, b: Diagnoser) -> list[str]:
    out = []
    if a.cfg != b.cfg:
        out.append("hrsg_diagnosis parameters")
    if a.inversion.model != b.inversion.model:
        out.append("model parameters (config/plant.yaml)")
    if a.u_max_kg_s != b.u_max_kg_s:
        out.append(f"valve range ({a.u_max_kg_s:g} vs {b.u_max_kg_s:g} kg/s)")
    if a.setpoint_c != b.setpoint_c:
        out.append(f"setpoint_c ({a.setpoint_c:g} vs {b.setpoint_c:g} degC)")
    return out


def load(path: str | Path, expected: Diagnoser) -> tuple[Diagnoser, int]:
    """The diagnoser saved in ``path`` and the index of the last sample it took. ``expected``:
    a fresh diagnoser of the running configuration; a checkpoint of another configuration,
    model, valve range or setpoint raises :class:`CheckpointError` naming what differs, as
    does a file that is not a diagnosis checkpoint. Raises OSError if unreadable."""
    raw = Path(path).read_bytes()
    try:
        doc = _Unpickler(io.BytesIO(raw)).load()
    except CheckpointError:
        raise
    except Exception as exc:  # a truncated or foreign file: say so, never crash the node
        raise CheckpointError(f"{path}: not a readable diagnosis checkpoint ({exc})") from exc
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a diagnosis checkpoint")
    if doc.get("version") != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {doc.get('version')}, this "
                              f"diagnosis reads version {VERSION}")
    diagnoser = doc.get("diagnoser")
    if not isinstance(diagnoser, Diagnoser):
        raise CheckpointError(f"{path}: holds no diagnoser")
    differs = _differences(diagnoser, expected)
    if differs:
        raise CheckpointError(f"{path}: taken with other {', '.join(differs)}")
    return diagnoser, int(doc["sample_index"])
