"""config/foxglove/hrsg.json: a complete Foxglove layout whose every message path names a channel
the live view serves (and our bags carry) and a field of that channel's schema."""
from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from hrsg_bags.schemas import HRSG_TOPIC_TYPES, message_definition
from hrsg_live.derive import SCHEMAS

LAYOUT = Path(__file__).resolve().parents[2] / "config" / "foxglove" / "hrsg.json"


def _leaves(tree: Any) -> Iterator[str]:
    if isinstance(tree, str):
        yield tree
        return
    assert set(tree) >= {"first", "second", "direction"}, tree
    assert tree["direction"] in ("row", "column")
    yield from _leaves(tree["first"])
    yield from _leaves(tree["second"])


def _root_fields(type_name: str) -> set[str]:
    root = message_definition(type_name).split("\n" + "=" * 80 + "\n", 1)[0]
    fields = set()
    for line in root.splitlines():
        parts = line.split("#", 1)[0].split()
        if len(parts) >= 2 and "=" not in parts[1]:
            fields.add(parts[1])
    return fields


def _fields(topic: str) -> set[str]:
    if topic in SCHEMAS:
        return set(SCHEMAS[topic]["properties"])
    return _root_fields(HRSG_TOPIC_TYPES[topic])


def _split(message_path: str) -> tuple[str, str | None]:
    channels = sorted(set(HRSG_TOPIC_TYPES) | set(SCHEMAS), key=len, reverse=True)
    for channel in channels:
        if message_path == channel:
            return channel, None
        if message_path.startswith(channel + "."):
            return channel, message_path[len(channel) + 1:].split(".")[0]
    raise AssertionError(f"{message_path}: no channel of the live view")


def _message_paths(config: dict[str, Any]) -> list[str]:
    out = [p["value"] for p in config.get("paths", [])]
    out += [config[k] for k in ("path", "topicPath", "topicToRender") if k in config]
    return out


def test_the_layout_is_complete_and_every_path_resolves() -> None:
    doc = json.loads(LAYOUT.read_text())
    panels = list(_leaves(doc["layout"]))
    assert sorted(panels) == sorted(doc["configById"]), "panels without config or unused config"
    kinds = {p.split("!", 1)[0] for p in panels}
    assert {"Plot", "Indicator", "StateTransitions", "DiagnosticSummary"} <= kinds
    seen: set[str] = set()
    for panel, config in doc["configById"].items():
        paths = _message_paths(config)
        assert paths, f"{panel} shows nothing"
        for path in paths:
            channel, field = _split(path)
            seen.add(channel)
            if field is not None:
                assert field in _fields(channel), f"{panel}: {path}: no field {field}"
    # what the issue asks to see at a glance
    for channel in (*SCHEMAS, "/hrsg/measurement", "/hrsg/fault_estimate",
                    "/hrsg/state_estimate", "/hrsg/valve_command", "/hrsg/truth", "/diagnostics"):
        assert channel in seen, f"the layout does not show {channel}"


@pytest.mark.parametrize("path", ["/hrsg/measurement.x1", "/nope.x", "/hrsg/live/health.lvl"])
def test_the_check_catches_a_wrong_path(path: str) -> None:
    with pytest.raises(AssertionError):
        channel, field = _split(path)
        assert field in _fields(channel)


# The panel title is read from one config key per client: Foxglove's `foxglovePanelTitle`,
# Lichtblick's `lichtblickPanelTitle` (renamed in Lichtblick's pull request #518); a plain
# `title` is read by neither.
TITLE_KEYS = ("foxglovePanelTitle", "lichtblickPanelTitle")


def test_every_panel_has_its_title_for_both_clients() -> None:
    doc = json.loads(LAYOUT.read_text())
    for panel, config in doc["configById"].items():
        titles = [config.get(key) for key in TITLE_KEYS]
        assert isinstance(titles[0], str) and titles[0], f"{panel}: no {TITLE_KEYS[0]}"
        assert titles[1] == titles[0], f"{panel}: {TITLE_KEYS[1]} differs from {TITLE_KEYS[0]}"
        assert "title" not in config, f"{panel}: `title` is read by no client"
