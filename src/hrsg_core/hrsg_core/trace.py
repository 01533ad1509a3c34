"""The closed-loop trace: one row per sample, built from the signals the cores exchange.

:class:`TraceBuilder` is fed the same objects the ROS graph carries (``Measurement``, ``Truth``,
``StateEstimate``, ``FaultEstimate``, ``ValveCommand`` from :mod:`hrsg_core.signals`),
each keyed by its ``sample_index``; the in-process harness calls :meth:`TraceBuilder.add` once
per sample, the orchestrator calls the per-signal ``record_*`` methods as recorded messages
arrive (in any order). :meth:`TraceBuilder.build` returns a :class:`Trace` (column name ->
numpy array), which :func:`write_trace_csv` / :func:`read_trace_csv` store as ``trace.csv``.
:class:`TraceStream` hands a long run's rows on in blocks instead (to :func:`append_trace_rows`,
:class:`~hrsg_core.metrics.MetricsAccumulator` and :class:`DecimatedTrace`), so its memory does
not grow with the run's length.

Row k (t_k = k dt): 20 fixed columns (``t_s``, truth, measurement, estimates, ``u_cmd_kg_s`` =
cmd_k applied over [t_k, t_{k+1}), ``u_eff_kg_s`` the spray over that same interval, NaN on the
last row of a recording without the closing truth), then the extras. A sample whose signal was
never recorded holds NaN (float columns), -1 (int), False (bool) or "" (str).
Every column: docs/method-notes.md, "Run outputs, valid runs and long runs", ``hrsg_core/trace.py``.
"""
from __future__ import annotations

import csv
import math
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

from hrsg_core.signals import FaultEstimate, Measurement, StateEstimate, Truth, ValveCommand

#: The fixed leading columns of trace.csv, in this order.
CORE_COLUMNS: tuple[str, ...] = (
    "t_s", "x1_c", "x1_meas_c", "x1_ref_c", "x2_c", "x1_hat_c", "x2_hat_c", "phi", "phi_hat",
    "phi_confidence", "leak", "u_cmd_kg_s", "u_eff_kg_s",
    "d1", "d2", "d3", "d4", "d5", "d6", "d7",
)

#: Extra columns written after :data:`CORE_COLUMNS`, in this order.
EXTRA_COLUMNS: tuple[str, ...] = (
    "sample_index", "e1_c", "est_valid", "learning_active", "fault_status", "pinn_loss",
    "excitation_kg_s", "v_unclamped_kg_s", "phi_hat_used", "mode", "saturated",
    "valve_pos_kg_s", "valve_pos_valid", "u_meas_cmd_kg_s", "x2_meas_c",
)

COLUMNS: tuple[str, ...] = CORE_COLUMNS + EXTRA_COLUMNS

_INT_COLUMNS = frozenset({"sample_index", "fault_status"})
_BOOL_COLUMNS = frozenset({"est_valid", "learning_active", "saturated", "valve_pos_valid"})
_STR_COLUMNS = frozenset({"mode"})


def column_kind(name: str) -> str:
    """``"float"``, ``"int"``, ``"bool"`` or ``"str"``: how a known column is stored."""
    if name in _INT_COLUMNS:
        return "int"
    if name in _BOOL_COLUMNS:
        return "bool"
    if name in _STR_COLUMNS:
        return "str"
    return "float"


def _empty(kind: str, n: int) -> np.ndarray:
    if kind == "int":
        return np.full(n, -1, dtype=np.int64)
    if kind == "bool":
        return np.zeros(n, dtype=bool)
    if kind == "str":
        return np.full(n, "", dtype=object)
    return np.full(n, np.nan, dtype=np.float64)


@dataclass
class Trace:
    """A finished trace: ``columns`` (ordered names) and one numpy array per column.

    Float columns are float64, ``sample_index``/``fault_status`` int64, flags bool, ``mode``
    an object array of str. Index with ``trace["x1_c"]``.
    """

    data: dict[str, np.ndarray]
    columns: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        if not self.columns:
            self.columns = tuple(self.data)
        lengths = {len(self.data[c]) for c in self.columns}
        if len(lengths) > 1:
            raise ValueError(f"trace columns have different lengths: {sorted(lengths)}")

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    def __contains__(self, name: object) -> bool:
        return name in self.data

    def __len__(self) -> int:
        return len(self.data[self.columns[0]]) if self.columns else 0

    @property
    def n_samples(self) -> int:
        return len(self)

    @property
    def dt_s(self) -> float:
        """Sample period, from the first two ``t_s`` values (NaN for fewer than two rows)."""
        t = self.data["t_s"]
        return float(t[1] - t[0]) if len(t) >= 2 else math.nan

    def rows(self) -> Iterator[dict[str, object]]:
        """Row dicts (slow; for tests and debugging)."""
        for i in range(len(self)):
            yield {c: self.data[c][i] for c in self.columns}


class TraceBuilder:
    """Collects per-sample signals into preallocated arrays; :meth:`build` makes the trace.

    ``n_samples`` rows are allocated, for sample indices ``first_index .. first_index +
    n_samples - 1`` (a block of a longer run: :class:`TraceStream`). Truth is also accepted
    for the index after the last row (the closing truth after the last command), which only
    supplies the last row's ``u_eff_kg_s``. Signals with an index outside that range raise
    ``IndexError``; recording the same sample twice overwrites it (last write wins).
    """

    def __init__(self, n_samples: int, first_index: int = 0) -> None:
        if n_samples < 0:
            raise ValueError(f"n_samples must be >= 0, got {n_samples}")
        self.n_samples = int(n_samples)
        self.first_index = int(first_index)
        n = self.n_samples
        self._f = {name: _empty(column_kind(name), n) for name in COLUMNS}
        # u_eff of the interval ending at sample k, k = 0..n (index n: closing truth).
        self._u_eff_ending = np.full(n + 1, np.nan, dtype=np.float64)
        # Local bindings used by the hot path (add / record_*).
        f = self._f
        self._t, self._x1m, self._d = f["t_s"], f["x1_meas_c"], [f[f"d{i}"] for i in range(1, 8)]
        self._ucmd_meas, self._vpos, self._vpos_ok = f["u_meas_cmd_kg_s"], f["valve_pos_kg_s"], f[
            "valve_pos_valid"]
        self._x2m = f["x2_meas_c"]
        self._x1, self._x2, self._phi, self._leak, self._ref = (
            f["x1_c"], f["x2_c"], f["phi"], f["leak"], f["x1_ref_c"])
        self._x1h, self._x2h, self._e1, self._evalid = (
            f["x1_hat_c"], f["x2_hat_c"], f["e1_c"], f["est_valid"])
        self._phih, self._conf, self._learn, self._status, self._loss, self._exc = (
            f["phi_hat"], f["phi_confidence"], f["learning_active"], f["fault_status"],
            f["pinn_loss"], f["excitation_kg_s"])
        self._u, self._v, self._phiu, self._mode, self._sat = (
            f["u_cmd_kg_s"], f["v_unclamped_kg_s"], f["phi_hat_used"], f["mode"], f["saturated"])
        self._idx = f["sample_index"]

    def _check(self, index: int, limit: int) -> int:
        k = index - self.first_index
        if not 0 <= k < limit:
            raise IndexError(f"sample_index {index} outside {self.first_index}.."
                             f"{self.first_index + limit - 1}")
        return k

    def record_measurement(self, m: Measurement) -> None:
        k = self._check(int(m.sample_index), self.n_samples)
        self._idx[k] = m.sample_index
        self._t[k] = m.t_s
        self._x1m[k] = m.x1_c
        d = m.d
        dcols = self._d
        dcols[0][k], dcols[1][k], dcols[2][k], dcols[3][k] = d.d1, d.d2, d.d3, d.d4
        dcols[4][k], dcols[5][k], dcols[6][k] = d.d5, d.d6, d.d7
        self._ucmd_meas[k] = m.u_cmd_kg_s
        self._vpos[k] = m.valve_pos_kg_s
        self._vpos_ok[k] = m.valve_pos_valid
        self._x2m[k] = m.x2_c

    def record_truth(self, tr: Truth) -> None:
        k = self._check(int(tr.sample_index), self.n_samples + 1)
        self._u_eff_ending[k] = tr.u_eff_kg_s
        if k == self.n_samples:
            return
        self._x1[k] = tr.x1_c
        self._x2[k] = tr.x2_c
        self._phi[k] = tr.phi
        self._leak[k] = tr.leak_frac
        self._ref[k] = tr.x1_ref_c

    def record_state(self, e: StateEstimate) -> None:
        k = self._check(int(e.sample_index), self.n_samples)
        self._x1h[k] = e.x1_hat_c
        self._x2h[k] = e.x2_hat_c
        self._e1[k] = e.e1_c
        self._evalid[k] = e.valid

    def record_fault(self, fe: FaultEstimate) -> None:
        k = self._check(int(fe.sample_index), self.n_samples)
        self._phih[k] = fe.phi_hat
        self._conf[k] = fe.confidence
        self._learn[k] = fe.learning_active
        self._status[k] = fe.status
        self._loss[k] = fe.loss
        self._exc[k] = fe.excitation_kg_s

    def record_command(self, c: ValveCommand) -> None:
        k = self._check(int(c.sample_index), self.n_samples)
        self._u[k] = c.u_kg_s
        self._v[k] = c.v_unclamped_kg_s
        self._phiu[k] = c.phi_hat_used
        self._mode[k] = c.mode
        self._sat[k] = c.saturated

    def record_final_u_eff(self, u_eff_kg_s: float) -> None:
        """The effective spray over the last row's interval [t_{n-1}, t_n) (closing value)."""
        self._u_eff_ending[self.n_samples] = u_eff_kg_s

    def add(self, meas: Measurement, truth: Truth, est: StateEstimate, fault: FaultEstimate,
            cmd: ValveCommand) -> None:
        """Record all five signals of one sample (the harness's per-sample call)."""
        self.record_measurement(meas)
        self.record_truth(truth)
        self.record_state(est)
        self.record_fault(fault)
        self.record_command(cmd)

    def build(self, n_rows: int | None = None) -> Trace:
        """The trace of the first ``n_rows`` samples (default all ``n_samples``).

        Row k's ``u_eff_kg_s`` is the u_eff reported at sample k+1 (same interval as row k's
        command); NaN where that truth was not recorded.
        """
        n = self.n_samples if n_rows is None else int(n_rows)
        if not 0 <= n <= self.n_samples:
            raise ValueError(f"n_rows {n} outside 0..{self.n_samples}")
        data = {name: self._f[name][:n].copy() for name in COLUMNS}
        data["u_eff_kg_s"] = self._u_eff_ending[1:n + 1].copy()
        return Trace(data=data, columns=COLUMNS)


def _fmt(kind: str, values: np.ndarray) -> list[str]:
    if kind == "float":
        return [repr(float(v)) for v in values.tolist()]
    if kind == "bool":
        return ["1" if v else "0" for v in values.tolist()]
    return [str(v) for v in values.tolist()]


def write_trace_csv(trace: Trace, path: str | Path) -> Path:
    """Write ``trace`` to ``path`` (header row of column names, then one row per sample).

    Floats are written with Python's shortest round-trip repr (``nan`` for NaN), flags as
    0/1, so :func:`read_trace_csv` restores the arrays exactly.
    """
    path = Path(path)
    with path.open("w", newline="") as fh:
        append_trace_rows(trace, fh, header=True)
    return path


def append_trace_rows(trace: Trace, fh: TextIO, *, header: bool = False) -> None:
    """Write ``trace``'s rows (and first the header row if ``header``) to an open text file,
    formatted as :func:`write_trace_csv` does."""
    cols = list(trace.columns)
    formatted = [_fmt(column_kind(c) if c in COLUMNS else _guess_kind(trace[c]), trace[c])
                 for c in cols]
    writer = csv.writer(fh, lineterminator="\n")
    if header:
        writer.writerow(cols)
    writer.writerows(zip(*formatted))


def _guess_kind(values: np.ndarray) -> str:
    if values.dtype == bool:
        return "bool"
    if np.issubdtype(values.dtype, np.integer):
        return "int"
    if values.dtype == object:
        return "str"
    return "float"


def _parse(kind: str, raw: list[str], name: str, path: Path) -> np.ndarray:
    try:
        if kind == "float":
            return np.array([float(v) for v in raw], dtype=np.float64)
        if kind == "int":
            return np.array([int(v) for v in raw], dtype=np.int64)
        if kind == "bool":
            out = np.zeros(len(raw), dtype=bool)
            for i, v in enumerate(raw):
                if v not in ("0", "1"):
                    raise ValueError(f"expected 0 or 1, got {v!r}")
                out[i] = v == "1"
            return out
    except ValueError as exc:
        raise ValueError(f"{path}: column {name}: {exc}") from None
    return np.array(raw, dtype=object)


def read_trace_csv(path: str | Path) -> Trace:
    """Read a ``trace.csv`` written by :func:`write_trace_csv`.

    Known columns get their documented type; unknown extra columns are read as float if every
    value parses, else as str. Raises ``ValueError`` naming the file if a core column is
    missing or out of order.
    """
    path = Path(path)
    with path.open(newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            raise ValueError(f"{path}: empty file (no header row)") from None
        rows = list(reader)
    if tuple(header[:len(CORE_COLUMNS)]) != CORE_COLUMNS:
        raise ValueError(f"{path}: header does not start with the trace columns "
                         f"{list(CORE_COLUMNS)}")
    for i, row in enumerate(rows):
        if len(row) != len(header):
            raise ValueError(f"{path}: row {i + 2} has {len(row)} fields, header has {len(header)}")
    by_col = list(zip(*rows)) if rows else [() for _ in header]
    data: dict[str, np.ndarray] = {}
    for name, raw in zip(header, by_col):
        raw_list = list(raw)
        if name in COLUMNS:
            data[name] = _parse(column_kind(name), raw_list, name, path)
        else:
            try:
                data[name] = _parse("float", raw_list, name, path)
            except ValueError:
                data[name] = np.array(raw_list, dtype=object)
    return Trace(data=data, columns=tuple(header))


def trace_from_columns(columns: Mapping[str, Iterable[object]]) -> Trace:
    """A trace from plain sequences (tests, synthetic signals); known columns get their type."""
    data: dict[str, np.ndarray] = {}
    for name, values in columns.items():
        kind = column_kind(name)
        dtype = {"float": np.float64, "int": np.int64, "bool": bool, "str": object}[kind]
        data[name] = np.asarray(list(values), dtype=dtype)
    return Trace(data=data, columns=tuple(columns))


class TraceStream:
    """A run's trace fed one sample at a time (:meth:`add`) and handed on in blocks of rows.

    Rows are built in blocks of ``block`` samples (:class:`TraceBuilder` with ``first_index``);
    each finished block (a :class:`Trace`, rows in order, ``u_eff_kg_s`` as in
    :meth:`TraceBuilder.build`) goes to every callable of ``sinks``, then is dropped, so memory
    does not depend on ``n_samples``. :meth:`finish` takes the closing effective spray and
    flushes the last block. Samples must arrive in index order, each exactly once.
    """

    def __init__(self, n_samples: int, sinks: Iterable[Callable[[Trace], object]],
                 block: int = 4096) -> None:
        if block < 1:
            raise ValueError(f"block must be >= 1, got {block}")
        self.n_samples = int(n_samples)
        self.block = int(block)
        self.sinks = list(sinks)
        self._next = 0
        self._builder = self._new_builder(0)

    def _new_builder(self, first: int) -> TraceBuilder:
        return TraceBuilder(min(self.block, self.n_samples - first), first_index=first)

    def _flush(self) -> None:
        chunk = self._builder.build()
        for sink in self.sinks:
            sink(chunk)

    def add(self, meas: Measurement, truth: Truth, est: StateEstimate, fault: FaultEstimate,
            cmd: ValveCommand) -> None:
        """Record sample ``meas.sample_index`` (the next one); raises IndexError otherwise."""
        k = int(meas.sample_index)
        if k != self._next:
            raise IndexError(f"sample_index {k}: expected {self._next}")
        b = self._builder
        if k == b.first_index + b.n_samples:       # block full: truth k closes its last row
            b.record_truth(truth)
            self._flush()
            self._builder = b = self._new_builder(k)
        b.add(meas, truth, est, fault, cmd)
        self._next = k + 1

    def finish(self, final_u_eff_kg_s: float) -> None:
        """Close the last row with the plant's effective spray after its last command; flush."""
        if self._next != self.n_samples:
            raise ValueError(f"{self._next} of {self.n_samples} samples recorded")
        self._builder.record_final_u_eff(final_u_eff_kg_s)
        self._flush()


class DecimatedTrace:
    """A bounded copy of a streamed trace for plots: every ``step``-th row, at most
    ``max_rows`` rows (``step = ceil(n_samples / max_rows)``). Use as a :class:`TraceStream`
    sink; :meth:`build` returns the kept rows as a :class:`Trace`."""

    def __init__(self, n_samples: int, max_rows: int = 20000) -> None:
        self.step = max(1, -(-int(n_samples) // max(1, int(max_rows))))
        self._parts: list[Trace] = []

    def __call__(self, chunk: Trace) -> None:
        keep = chunk["sample_index"] % self.step == 0
        self._parts.append(Trace({c: chunk[c][keep] for c in chunk.columns}, chunk.columns))

    def build(self) -> Trace:
        if not self._parts:
            return Trace({c: _empty(column_kind(c), 0) for c in COLUMNS}, COLUMNS)
        cols = self._parts[0].columns
        return Trace({c: np.concatenate([p[c] for p in self._parts]) for c in cols}, cols)


def time_axis(trace: Trace) -> tuple[float, str]:
    """Seconds per plotted time unit and the axis label (minutes for runs over 30 min)."""
    t = trace["t_s"]
    if len(t) and t[-1] > 1800.0:
        return 60.0, "time, min"
    return 1.0, "time, s"
