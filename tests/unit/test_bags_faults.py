"""Damaged and mistyped bags fail with one line naming the file and the fault, never a traceback:
from the readers, from ``python -m hrsg_bags info`` (exit 2) and from ``hrsg replay`` (exit 2,
before any node starts). Every bag is written here and then damaged the way it happens."""
from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from mcap.reader import make_reader
from std_msgs.msg import Float64

from hrsg_bags.errors import BagError
from hrsg_bags.metadata import read_metadata
from hrsg_bags.reader import mcap_channels, read_bag_mcap, read_bag_rosbags
from hrsg_msgs.msg import PlantMeasurement
from hrsg_recorder.offline import write_bag

N = 60


def _measurement(k: int) -> PlantMeasurement:
    m = PlantMeasurement()
    m.header.stamp.sec = k
    m.sample_index = k
    m.t_s = float(k)
    m.dt_s = 1.0
    m.x1_c = 540.0 + 0.01 * k
    m.source = PlantMeasurement.SOURCE_SIMULATOR
    return m


def _good_bag(bag: Path) -> Path:
    """A complete bag of N measurements in several chunks; returns its MCAP file."""
    write_bag(bag, {"/hrsg/measurement": [_measurement(k) for k in range(N)]},
                   chunk_size_bytes=700, custom_data={"hrsg_synthetic": "true"})
    return bag / f"{bag.name}_0.mcap"


def _truncated(bag: Path) -> str:
    mcap = _good_bag(bag)
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) * 3 // 5])           # a copy cut off mid-file
    return (re.escape(f"{mcap}: truncated MCAP") + ".*"
            + re.escape(f"run `python -m hrsg_bags recover {bag}`"))


def _flipped(bag: Path) -> str:
    mcap = _good_bag(bag)
    with open(mcap, "rb") as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    data = bytearray(mcap.read_bytes())
    mid = chunks[1].chunk_start_offset + chunks[1].chunk_length // 2
    for i in range(mid, mid + 8):
        data[i] ^= 0x5A                                      # flipped bits inside chunk 2's data
    mcap.write_bytes(bytes(data))
    return re.escape(f"{mcap}: corrupt MCAP (") + ".*" + re.escape("--force")


def _binary_metadata(bag: Path) -> str:
    _good_bag(bag)
    (bag / "metadata.yaml").write_bytes(bytes(range(256)) * 4)
    return re.escape(f"{bag / 'metadata.yaml'}: not a rosbag2 metadata file (unreadable YAML")


def _garbage_yaml_metadata(bag: Path) -> str:
    _good_bag(bag)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [version: 9\n  : {{\n")
    return re.escape(f"{bag / 'metadata.yaml'}: not a rosbag2 metadata file (unreadable YAML")


def _incomplete_metadata(bag: Path) -> str:
    _good_bag(bag)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  version: 9\n")
    return re.escape(f"{bag / 'metadata.yaml'}: rosbag2_bagfile_information.storage_identifier "
                     "is missing, expected a str")


def _missing_metadata(bag: Path) -> str:
    _good_bag(bag)
    (bag / "metadata.yaml").unlink()
    return (re.escape(f"{bag / 'metadata.yaml'} not found") + ".*"
            + re.escape(f"run `python -m hrsg_bags recover {bag}`"))


def _wrong_type(bag: Path) -> str:
    write_bag(bag, {"/hrsg/measurement": [(k * 1_000_000_000, Float64(data=float(k)))
                                               for k in range(N)]})
    return re.escape(f"{bag / 'metadata.yaml'}: topic /hrsg/measurement is recorded as "
                     "std_msgs/msg/Float64, but /hrsg/measurement carries "
                     "hrsg_msgs/msg/PlantMeasurement")


FAULTS: dict[str, Callable[[Path], str]] = {
    "truncated": _truncated, "flipped_bytes": _flipped, "binary_metadata": _binary_metadata,
    "garbage_yaml_metadata": _garbage_yaml_metadata,
    "incomplete_metadata": _incomplete_metadata, "missing_metadata": _missing_metadata,
    "wrong_type": _wrong_type,
}


def _one_line(text: str, prefix: str, pattern: str) -> None:
    lines = text.strip().splitlines()
    assert len(lines) == 1, text
    assert lines[0].startswith(prefix) and "Traceback" not in text, text
    assert re.search(pattern, lines[0]), (pattern, lines[0])


@pytest.mark.parametrize("fault", FAULTS)
def test_readers_raise_one_line_naming_the_file(fault: str, tmp_path: Path) -> None:
    from hrsg_replay.bag_source import BagSource

    bag = tmp_path / "bag"
    pattern = FAULTS[fault](bag)
    readers: list[Callable[[Path], object]] = [read_bag_mcap, BagSource]
    if fault != "flipped_bytes":        # these two read no chunk CRC (rosbags; summary only)
        readers += [read_bag_rosbags, mcap_channels]
    for read in readers:
        with pytest.raises(BagError) as err:
            read(bag)
        _one_line(str(err.value), str(tmp_path), pattern)


@pytest.mark.parametrize("fault", FAULTS)
def test_info_exits_2_with_one_line(fault: str, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    pattern = FAULTS[fault](bag)
    out = subprocess.run([sys.executable, "-m", "hrsg_bags", "info", str(bag)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stdout + out.stderr
    _one_line(out.stderr, "hrsg_bags: error: ", pattern)


@pytest.mark.parametrize("mode", ["graph", "in-process"])
@pytest.mark.parametrize("fault", FAULTS)
def test_hrsg_replay_exits_2_before_any_node_starts(fault: str, mode: str, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    from hrsg_bringup.commands import replay as cmd_replay

    bag = tmp_path / "bag"
    pattern = FAULTS[fault](bag)
    out = tmp_path / "out"
    extra = ["--in-process"] if mode == "in-process" else ["--connect-timeout", "1"]
    assert cmd_replay.run([str(bag), "--out", str(out), *extra]) == 2
    captured = capsys.readouterr()
    _one_line(captured.err, "hrsg replay: error: ", pattern)
    assert "started" not in captured.out + captured.err     # no node process was started
    assert not out.exists()


def test_info_of_an_intact_bag(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    _good_bag(bag)
    out = subprocess.run([sys.executable, "-m", "hrsg_bags", "info", str(bag)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert f"{N} messages" in out.stdout and "readers agree" in out.stdout
    assert "data: SYNTHETIC data" in out.stdout


def test_the_advised_recovery_gives_a_readable_bag(tmp_path: Path) -> None:
    """The command a truncated or corrupt bag's error names makes it readable again, up to
    the last intact chunk, marked interrupted."""
    for fault in ("truncated", "flipped_bytes"):
        bag = tmp_path / fault
        FAULTS[fault](bag)
        with pytest.raises(BagError) as err:
            read_bag_mcap(bag)
        argv = re.search(r"`python -m (hrsg_bags recover [^`]*)`", str(err.value))
        assert argv, err.value
        out = subprocess.run([sys.executable, "-m", *argv.group(1).split()],
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        got = read_bag_mcap(bag)["/hrsg/measurement"]
        assert 0 < len(got) < N, fault
        assert [m.fields["sample_index"] for m in got] == list(range(len(got)))
        assert read_metadata(bag)["custom_data"]["hrsg_interrupted"] == "true"


def test_info_of_what_is_not_a_bag(tmp_path: Path) -> None:
    for path in (tmp_path / "missing", tmp_path / "empty"):
        if path.name == "empty":
            path.mkdir()
            (path / "metadata.yaml").write_text("rosbag2_bagfile_information: 7\n")
        out = subprocess.run([sys.executable, "-m", "hrsg_bags", "info", str(path)],
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 2, out.stdout + out.stderr
        _one_line(out.stderr, "hrsg_bags: error: ", re.escape(str(path)))
