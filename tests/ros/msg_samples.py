"""Deterministic, non-default sample messages for the ROS tests (test and helper processes).

:func:`fill` walks ``get_fields_and_field_types()`` of a message class, so a field added to a
.msg file later is filled (and therefore checked) without touching the tests; a field of a
type this generator does not know makes it raise, so the tests fail instead of skipping it.
"""
from __future__ import annotations

import importlib
import math
import os
import queue
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

from hrsg_bags.schemas import HRSG_TOPIC_TYPES

# One topic per hrsg_msgs type, plus /clock and /diagnostics (the recorder's --all-hrsg set).
SAMPLE_TOPICS: dict[str, str] = dict(HRSG_TOPIC_TYPES)
# Every hrsg_msgs message, from the package's .msg files (a new message is covered automatically).
HRSG_MSG_TYPES: tuple[str, ...] = tuple(sorted(
    p.stem
    for p in (Path(__file__).resolve().parents[2] / "src" / "hrsg_msgs" / "msg").glob("*.msg")))
ROUNDTRIP_TOPICS: dict[str, str] = {f"/roundtrip/{t}": f"hrsg_msgs/msg/{t}" for t in HRSG_MSG_TYPES}


def message_class(type_name: str) -> type:
    pkg, ns, name = type_name.split("/") if type_name.count("/") == 2 else (
        type_name.split("/")[0], "msg", type_name.split("/")[1])
    return getattr(importlib.import_module(f"{pkg}.{ns}"), name)


def _scalar(typ: str, k: int, j: int, name: str) -> Any:
    """A non-default value of a primitive type; k = sample number, j = field position."""
    if typ in ("double", "float"):
        v = 1000.0 * (k + 1) + j + 0.125
        return -v if j % 2 else v
    if typ == "boolean":
        return True
    if typ == "octet":
        return bytes([1 + (k + j) % 3])
    if typ in ("uint8", "char"):
        return 1 + (k + j) % 250
    if typ == "int8":
        return -1 - (k + j) % 100
    if typ == "uint16":
        return 40000 + k + j
    if typ == "int16":
        return -20000 - k - j
    if typ == "uint32":
        return 3_000_000_000 + k + j
    if typ == "int32":
        return -2_000_000_000 + k + j
    if typ == "uint64":
        return 2**40 + 1000 * k + j
    if typ == "int64":
        return -(2**40) - 1000 * k - j
    if typ == "string":
        return f"{name}-ü-{k}"
    raise TypeError(f"msg_samples: no generator for field type {typ!r} ({name}); extend _scalar")


def fill(cls: type, k: int) -> Any:
    """An instance of ``cls`` with a non-default value in every field (recursively)."""
    msg = cls()
    fields = cls.get_fields_and_field_types()
    for j, (name, typ) in enumerate(fields.items()):
        if typ == "builtin_interfaces/Time":
            from builtin_interfaces.msg import Time
            value: Any = Time(sec=1_700_000_000 + k, nanosec=123_456_000 + j)
        elif typ.startswith("sequence<") or typ.endswith("]"):
            inner = typ[len("sequence<"):-1] if typ.startswith("sequence<") else typ.split("[")[0]
            if "/" in inner:
                value = [fill(message_class(inner), k * 10 + i) for i in range(2)]
            else:
                value = [_scalar(inner, k * 10 + i, j, name) for i in range(2)]
        elif "/" in typ:
            value = fill(message_class(typ), k)
        else:
            value = _scalar(typ, k, j, name)
        setattr(msg, name, value)
    return msg


def sample(topic: str, k: int) -> Any:
    """The k-th message published on ``topic`` in the recorder tests.

    Non-default everywhere; in addition a NaN on odd k (FaultEstimate.loss, which is NaN when
    no update happened; PlantMeasurement.valve_pos_kg_s with valve_pos_valid false) to check
    NaN survives both readers.
    """
    msg = fill(message_class(SAMPLE_TOPICS[topic]), k)
    if topic == "/hrsg/fault_estimate" and k % 2:
        msg.loss = math.nan
    if topic == "/hrsg/measurement" and k % 2:
        msg.valve_pos_kg_s = math.nan
        msg.valve_pos_valid = False
    if hasattr(msg, "sample_index"):
        msg.sample_index = k
    return msg


def ros_env(domain_id: int) -> dict[str, str]:
    """Environment for a helper process: our domain, DDS on loopback, unbuffered output."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    return env


class Proc:
    """A child process whose stdout lines are collected by a thread."""

    started: list[Proc] = []

    def __init__(self, args: list[str], env: dict[str, str]) -> None:
        self.p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  text=True, env=env)
        Proc.started.append(self)
        self.lines: queue.Queue[str] = queue.Queue()
        self.all: list[str] = []
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        assert self.p.stdout is not None
        for line in self.p.stdout:
            self.all.append(line.rstrip("\n"))
            self.lines.put(line.rstrip("\n"))

    def wait_line(self, prefix: str, timeout_s: float) -> str:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                if self.p.poll() is not None and self.lines.empty():
                    break
                continue
            if line.startswith(prefix):
                return line
        raise AssertionError(f"no line {prefix!r} within {timeout_s} s; output:\n"
                             + "\n".join(self.all))

    def wait(self, timeout_s: float) -> int:
        try:
            return self.p.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.p.kill()
            raise AssertionError("process did not exit; output:\n"
                                 + "\n".join(self.all)) from None

    @classmethod
    def reap(cls) -> None:
        """Kill (by their own pid) the helper processes a test left running, e.g. on failure."""
        for proc in cls.started:
            if proc.p.poll() is None:
                proc.p.kill()
                proc.p.wait(timeout=10)
        cls.started.clear()


def assert_same(a: Any, b: Any, path: str = "") -> None:
    """Assert equal, NaN == NaN, floats bit-exact; names the first differing field."""
    if isinstance(a, float) and isinstance(b, float):
        assert (math.isnan(a) and math.isnan(b)) or a == b, f"{path}: {a!r} != {b!r}"
    elif isinstance(a, dict) and isinstance(b, dict):
        assert a.keys() == b.keys(), f"{path}: fields {sorted(a)} != {sorted(b)}"
        for k in a:
            assert_same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), f"{path}: length {len(a)} != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{path}[{i}]")
    else:
        assert type(a) is type(b) and a == b, f"{path}: {a!r} != {b!r}"
