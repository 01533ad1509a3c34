"""Provenance of a bag's data: the ``custom_data`` keys of metadata.yaml, the labels shown for
them, and the rule that carries them from a source to every bag made from its data.

Values are strings (rosbag2 ``custom_data``). A bag is synthetic when its ``hrsg_synthetic``
is ``"true"``; interrupted when its ``hrsg_interrupted`` is ``"true"``, with what it holds:
``hrsg_interrupted_samples`` (/hrsg/measurement messages) and ``hrsg_interrupted_last_time_s``
(stamp of the last one, s; empty if none).
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping

SYNTHETIC = "hrsg_synthetic"
DATA = "hrsg_data"
INTERRUPTED = "hrsg_interrupted"
INTERRUPTED_BY = "hrsg_interrupted_by"
INTERRUPTED_SAMPLES = "hrsg_interrupted_samples"
INTERRUPTED_LAST_TIME = "hrsg_interrupted_last_time_s"
RECOVERED = "hrsg_recovered"
RECOVERY = "hrsg_recovery"
REPLAY_OF = "hrsg_replay_of"
NODES = "hrsg_nodes"
INTERRUPTION_KEYS = (INTERRUPTED, INTERRUPTED_BY, INTERRUPTED_SAMPLES, INTERRUPTED_LAST_TIME)
#: ``hrsg_interrupted_by`` of a bag rebuilt by ``python -m hrsg_bags recover``.
BY_RECOVERY = "writer killed or file cut short (recovered)"
#: ``hrsg_interrupted_by`` of a recording stopped (SIGINT/SIGTERM, lifecycle shutdown) early.
BY_STOP = "recorder stopped (SIGINT/SIGTERM or shutdown) before the recording was complete"


def _true(custom_data: Mapping[str, str] | None, key: str) -> bool:
    return str((custom_data or {}).get(key, "")).strip().lower() == "true"


def data_kind(synthetic: bool) -> str:
    """``"synthetic"`` or ``"plant data"`` (metrics.json ``data``)."""
    return "synthetic" if synthetic else "plant data"


def data_label(synthetic: bool) -> str:
    """``"SYNTHETIC data"`` or ``"plant data"`` (titles, console lines)."""
    return "SYNTHETIC data" if synthetic else "plant data"


def is_synthetic(custom_data: Mapping[str, str] | None, simulator_samples: bool = False) -> bool:
    """Synthetic if ``custom_data`` says so or every sample came from the simulator."""
    return _true(custom_data, SYNTHETIC) or bool(simulator_samples)


def is_interrupted(custom_data: Mapping[str, str] | None) -> bool:
    """Whether ``custom_data`` marks its bag as cut short."""
    return _true(custom_data, INTERRUPTED)


def interruption(by: str, samples: int, last_time_ns: int | None) -> dict[str, str]:
    """The entries of a bag cut short by ``by`` (e.g. ``SIGINT``) holding ``samples``
    /hrsg/measurement messages, the last stamped ``last_time_ns`` (ns; None: no message)."""
    return {INTERRUPTED: "true", INTERRUPTED_BY: by, INTERRUPTED_SAMPLES: str(int(samples)),
            INTERRUPTED_LAST_TIME: "" if last_time_ns is None else repr(last_time_ns / 1e9)}


def stop_is_interruption(samples: int, expected_samples: int | None) -> bool:
    """A stopped recorder cut its bag short unless it holds every expected sample
    (``expected_samples`` None: nobody said how many, so the bag is marked cut short)."""
    return expected_samples is None or samples < expected_samples


def derived(source_custom_data: Mapping[str, str] | None, *, synthetic: bool) -> dict[str, str]:
    """The entries a bag made from a source's data carries: ``hrsg_synthetic`` (``"true"`` if
    the source is synthetic by ``synthetic`` or by its own entries), the ``hrsg_data`` label
    (the source's for synthetic data, never "plant data" then), and the source's interruption
    entries when it was cut short."""
    src = dict(source_custom_data or {})
    syn = is_synthetic(src, synthetic)
    out = {SYNTHETIC: str(syn).lower(),
           DATA: src.get(DATA, data_label(True)) if syn else data_label(False)}
    if is_interrupted(src):
        out.update({k: str(src[k]) for k in INTERRUPTION_KEYS if k in src})
    return out


def replay_custom_data(source_custom_data: Mapping[str, str] | None, *, synthetic: bool,
                       description: str, nodes: Iterable[str]) -> dict[str, str]:
    """The entries of a bag re-recorded by a replay: what it replays (``hrsg_replay_of``), the
    :func:`derived` provenance of its source, and the replayed nodes (``hrsg_nodes``)."""
    return {REPLAY_OF: description, **derived(source_custom_data, synthetic=synthetic),
            NODES: ",".join(nodes)}


def simulator_custom_data() -> dict[str, str]:
    """The entries of a bag recorded from the simulator's graph (``hrsg run --record``)."""
    return {SYNTHETIC: "true", DATA: "SYNTHETIC data from the hrsg-ftc simulator; NOT plant data"}


def recovered(previous: Mapping[str, str] | None, recovery: str, samples: int,
              last_time_ns: int | None) -> dict[str, str]:
    """The entries of a bag rebuilt by recovery: its previous entries, ``hrsg_recovered``,
    ``hrsg_recovery`` (what was kept) and the interruption (unless already marked)."""
    out = {str(k): str(v) for k, v in (previous or {}).items()}
    out.update({RECOVERED: "true", RECOVERY: recovery})
    if not is_interrupted(out):
        out.update(interruption(BY_RECOVERY, samples, last_time_ns))
    return out


def recorder_args(custom_data: Mapping[str, str], expected_samples: int | None) -> list[str]:
    """Arguments of ``python -m hrsg_recorder.recorder`` that give it ``custom_data`` and the
    number of /hrsg/measurement messages a complete recording holds."""
    args = ["--custom-data", *(f"{k}={v}" for k, v in custom_data.items())] if custom_data else []
    if expected_samples is not None:
        args += ["--expect-samples", str(int(expected_samples))]
    return args


def parse_custom_data(entries: Iterable[str]) -> dict[str, str]:
    """``KEY=VALUE`` strings -> mapping; ValueError naming the entry if one has no ``=``."""
    out: dict[str, str] = {}
    for entry in entries:
        key, sep, value = entry.partition("=")
        if not sep or not key:
            raise ValueError(f"--custom-data entry {entry!r} is not KEY=VALUE")
        out[key] = value
    return out
