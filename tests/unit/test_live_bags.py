"""Our MCAP bags against MCAP's ``ros2`` profile, as Foxglove documents it and reads it.

The profile (MCAP format registry, "Profiles: ROS2" and "Schema encodings: ros2msg"): header
profile ``ros2``; every channel ``cdr`` with the metadata ``offered_qos_profiles``; every schema
``ros2msg``, named ``pkg/msg/Type``, its data the type's ``.msg`` text first, each dependency
after a line of exactly 80 ``=`` and a line ``MSG: <package resource name>``. Each committed bag
is checked against that text here, and read by Foxglove's own libraries
(tests/js/foxglove/bag_check.mjs: @mcap/core, @mcap/support, @foxglove/rosmsg,
@foxglove/rosmsg2-serialization): every message must decode with the schema the bag carries and
equal what our reader (hrsg_bags.reader) reads.
"""
from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest

from hrsg_bags.reader import read_bag_mcap
from hrsg_bags.schemas import qos_profiles_from_yaml

ROOT = Path(__file__).resolve().parents[2]
CLIENT_DIR = ROOT / "tests" / "js" / "foxglove"
BAGS = sorted(p.parent for p in (ROOT / "bags").glob("*/*.mcap"))

SEPARATOR = "=" * 80
NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*/msg/[A-Za-z][A-Za-z0-9_]*$")
DEP_RE = re.compile(r"^MSG: ([A-Za-z][A-Za-z0-9_]*)/(?:msg/)?([A-Za-z][A-Za-z0-9_]*)$")
PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
              "int32", "uint32", "int64", "uint64", "string", "wstring"}


def _sections(text: str) -> list[tuple[str | None, str]]:
    """(dependency name ``pkg/Type`` or None for the root, its text) of a ros2msg schema; raises
    AssertionError where the delimiters are not as the registry says."""
    lines = text.split("\n")
    out: list[tuple[str | None, list[str]]] = [(None, [])]
    i = 0
    while i < len(lines):
        line = lines[i]
        if line and set(line) == {"="}:
            assert line == SEPARATOR, f"a delimiter of {len(line)} '=', not 80"
            assert i + 1 < len(lines), "a delimiter without its MSG: line"
            dep = DEP_RE.match(lines[i + 1])
            assert dep, f"after the delimiter {lines[i + 1]!r}, not 'MSG: pkg/Type'"
            out.append((f"{dep.group(1)}/{dep.group(2)}", []))
            i += 2
            continue
        out[-1][1].append(line)
        i += 1
    return [(name, "\n".join(body)) for name, body in out]


def _field_types(body: str, package: str) -> set[str]:
    """``pkg/Type`` of every non-primitive field of one .msg text."""
    types: set[str] = set()
    for raw in body.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        typ = re.sub(r"\[[^\]]*\]$", "", line.split()[0]).split("<=")[0]
        if typ in PRIMITIVES:             # constants are of primitive types too
            continue
        parts = typ.split("/")
        types.add(f"{parts[0]}/{parts[-1]}" if len(parts) > 1 else f"{package}/{typ}")
    return types


def _bag_check(bag: Path, out: Path) -> dict[str, Any]:
    if not (CLIENT_DIR / "node_modules" / "@mcap" / "core").is_dir():
        pytest.fail(f"{CLIENT_DIR}/node_modules is missing: run make setup (npm ci there)")
    mcap = next(bag.glob("*.mcap"))
    run = subprocess.run([shutil.which("node") or "node", "bag_check.mjs", "--in", str(mcap),
                          "--out", str(out)], cwd=CLIENT_DIR, capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    return dict(json.loads(out.read_text()))


def _plain(value: Any) -> Any:
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "item"):
        return value.item()
    return value


def _equal(got: Any, want: Any) -> bool:
    if isinstance(want, float):
        g = float(got) if not isinstance(got, str) else float(got.replace("Infinity", "inf"))
        return (math.isnan(g) and math.isnan(want)) or g == want
    if isinstance(want, dict):
        return isinstance(got, dict) and set(got) == set(want) and \
            all(_equal(got[k], v) for k, v in want.items())
    if isinstance(want, list):
        return isinstance(got, list) and len(got) == len(want) and \
            all(_equal(g, w) for g, w in zip(got, want))
    if isinstance(want, bool):
        return bool(got) == want
    return bool(got == want)


def test_the_committed_bags_are_found() -> None:
    assert len(BAGS) >= 3, BAGS


@pytest.mark.parametrize("bag", BAGS, ids=[b.name for b in BAGS])
def test_bag_meets_the_ros2_profile_and_foxglove_reads_every_message(
        bag: Path, tmp_path: Path) -> None:
    got = _bag_check(bag, tmp_path / "check.json")
    assert got["header"]["profile"] == "ros2", got["header"]
    assert got["decodeErrors"] == [], got["decodeErrors"]
    schemas = {s["id"]: s for s in got["schemas"]}
    for ch in got["channels"]:
        where = f"{bag.name} {ch['topic']}"
        assert ch["messageEncoding"] == "cdr", where
        qos = ch["metadata"].get("offered_qos_profiles")
        assert isinstance(qos, str) and qos_profiles_from_yaml(qos), f"{where}: {ch['metadata']}"
        schema = schemas[ch["schemaId"]]
        assert schema["encoding"] == "ros2msg", where
        assert NAME_RE.match(schema["name"]), f"{where}: schema name {schema['name']!r}"
        sections = _sections(schema["text"])
        assert sections[0][0] is None and sections[0][1].strip(), f"{where}: no root definition"
        deps = [name for name, _ in sections[1:]]
        assert len(deps) == len(set(deps)), f"{where}: a dependency twice: {deps}"
        root_pkg = schema["name"].split("/")[0]
        needed: set[str] = set()
        for name, body in sections:
            needed |= _field_types(body, root_pkg if name is None else name.split("/")[0])
        assert needed <= set(deps), f"{where}: definitions missing: {sorted(needed - set(deps))}"
    # every message, decoded by Foxglove's CDR reader, equals what our reader reads
    ours = read_bag_mcap(bag)
    theirs: dict[str, list[dict[str, Any]]] = {}
    for m in got["messages"]:
        theirs.setdefault(m["topic"], []).append(m)
    assert set(theirs) == set(ours), (sorted(theirs), sorted(ours))
    for topic, msgs in ours.items():
        assert len(theirs[topic]) == len(msgs), topic
        for mine, fox in zip(sorted(msgs, key=lambda r: r.log_time_ns),
                             sorted(theirs[topic], key=lambda m: int(m["logTime"]))):
            assert int(fox["logTime"]) == mine.log_time_ns, topic
            assert _equal(fox["msg"], _plain(mine.fields)), \
                f"{topic} at {mine.log_time_ns}: {fox['msg']} != {_plain(mine.fields)}"


@pytest.mark.parametrize("text, problem", [
    ("float64 x\n" + "=" * 79 + "\nMSG: std_msgs/Header\nuint32 seq", "not 80"),
    ("float64 x\n" + SEPARATOR + "\nstd_msgs/Header\nuint32 seq", "not 'MSG: pkg/Type'"),
    ("float64 x\n" + SEPARATOR + "\nMSG:std_msgs/Header\nuint32 seq", "not 'MSG: pkg/Type'"),
])
def test_the_delimiter_check_catches_a_wrong_one(text: str, problem: str) -> None:
    with pytest.raises(AssertionError, match=problem):
        _sections(text)


def test_the_dependency_check_sees_a_missing_definition() -> None:
    sections = _sections("std_msgs/Header header\nPoint p\nfloat64[] v\nuint8 OK=0\n"
                         + SEPARATOR + "\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp")
    needed: set[str] = set()
    for name, body in sections:
        needed |= _field_types(body, "geometry_msgs" if name is None else name.split("/")[0])
    assert needed == {"std_msgs/Header", "geometry_msgs/Point", "builtin_interfaces/Time"}
