"""rosbag2 ``metadata.yaml`` (version 9, as Jazzy writes it): build, read, check.

A bag is a directory holding ``metadata.yaml`` and one MCAP file. :func:`read_metadata`
returns the ``rosbag2_bagfile_information`` mapping or raises :class:`BagError` with one line
naming the file and what is wrong (missing, not YAML, a key missing or of the wrong kind, an
hrsg topic with another type).
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

from hrsg_bags.errors import BagError, describe, recover_hint
from hrsg_bags.schemas import TopicSpec, check_topic_type

BAG_VERSION = 9                    # rosbag2 metadata version written by Jazzy
ROS_DISTRO = "jazzy"
STORAGE_IDENTIFIER = "mcap"
SERIALIZATION_FORMAT = "cdr"
METADATA_FILE = "metadata.yaml"
TRUNCATED_SUFFIX = ".truncated"
#: Keys of ``rosbag2_bagfile_information`` the readers use, with the kind each must be.
_REQUIRED: dict[str, type] = {"version": int, "storage_identifier": str, "duration": dict,
                              "starting_time": dict, "message_count": int,
                              "topics_with_message_count": list, "relative_file_paths": list}


def metadata_dict(mcap_name: str, topics: Iterable[tuple[TopicSpec, int]], message_count: int,
                  start_ns: int, duration_ns: int,
                  custom_data: Mapping[str, str] | None) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping (version 9, as Jazzy writes it); times in ns."""
    return {
        "version": BAG_VERSION,
        "storage_identifier": STORAGE_IDENTIFIER,
        "duration": {"nanoseconds": int(duration_ns)},
        "starting_time": {"nanoseconds_since_epoch": int(start_ns)},
        "message_count": int(message_count),
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": spec.name,
                    "type": spec.type_name,
                    "serialization_format": SERIALIZATION_FORMAT,
                    "offered_qos_profiles": [q.to_yaml_dict() for q in spec.offered_qos],
                    "type_description_hash": spec.type_hash,
                },
                "message_count": int(count),
            }
            for spec, count in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [mcap_name],
        "files": [{
            "path": mcap_name,
            "starting_time": {"nanoseconds_since_epoch": int(start_ns)},
            "duration": {"nanoseconds": int(duration_ns)},
            "message_count": int(message_count),
        }],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ROS_DISTRO,
    }



def metadata_yaml(meta: Mapping[str, Any]) -> str:
    """The text of ``metadata.yaml`` holding ``meta``."""
    return yaml.safe_dump({"rosbag2_bagfile_information": dict(meta)}, sort_keys=False)


def write_metadata(bag_dir: str | Path, meta: Mapping[str, Any]) -> Path:
    """Write ``metadata.yaml`` atomically (temporary file, then rename); returns its path."""
    path = Path(bag_dir) / METADATA_FILE
    tmp = path.with_name(METADATA_FILE + ".tmp")
    tmp.write_text(metadata_yaml(meta), encoding="utf-8")
    tmp.replace(path)
    return path


def bag_directory(bag_dir: str | Path) -> Path:
    """``bag_dir`` as a Path; :class:`BagError` if it is not a directory."""
    path = Path(bag_dir)
    if not path.is_dir():
        raise BagError(f"{path} is not a directory (a bag is a directory with metadata.yaml "
                       "and one .mcap file)")
    return path


def read_metadata(bag_dir: str | Path) -> dict[str, Any]:
    """The checked ``rosbag2_bagfile_information`` mapping of a bag's metadata.yaml.

    Raises :class:`BagError` (one line, naming the file) if the file is missing (with the
    recover command to run), not readable YAML, or lacks a key the readers need.
    """
    path = bag_directory(bag_dir) / METADATA_FILE
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise BagError(f"{path} not found (a bag whose writer was killed?): "
                       f"{recover_hint(bag_dir)}") from None
    except (UnicodeDecodeError, yaml.YAMLError) as exc:
        raise BagError(f"{path}: not a rosbag2 metadata file (unreadable YAML: "
                       f"{describe(exc)[:200]})") from None
    except OSError as exc:
        raise BagError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("rosbag2_bagfile_information"), dict):
        raise BagError(f"{path}: no rosbag2_bagfile_information mapping (not a rosbag2 bag)")
    meta: dict[str, Any] = data["rosbag2_bagfile_information"]
    check_metadata(path, meta)
    return meta


def check_metadata(path: str | Path, meta: Mapping[str, Any]) -> None:
    """Raise :class:`BagError` unless ``meta`` has the keys and kinds the readers use and every
    hrsg topic in it has its hrsg type."""
    for key, kind in _REQUIRED.items():
        value = meta.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise BagError(f"{path}: rosbag2_bagfile_information.{key} is "
                           f"{'missing' if value is None else repr(value)[:60]}, "
                           f"expected a {kind.__name__}")
    for i, entry in enumerate(meta["topics_with_message_count"]):
        tm = entry.get("topic_metadata") if isinstance(entry, dict) else None
        if not isinstance(tm, dict) or not isinstance(tm.get("name"), str) \
                or not isinstance(tm.get("type"), str):
            raise BagError(f"{path}: topics_with_message_count[{i}] has no topic_metadata "
                           "with a name and a type")
        check_topic_type(path, tm["name"], tm["type"])


def only_mcap(bag_dir: Path) -> Path:
    """The one ``*.mcap`` file of a bag directory; :class:`BagError` if there is not exactly one."""
    found = sorted(bag_directory(bag_dir).glob("*.mcap"))
    if len(found) != 1:
        raise BagError(f"{bag_dir}: expected one .mcap file, found {[p.name for p in found]}")
    return found[0]


def storage_file(bag_dir: str | Path) -> Path:
    """The bag's MCAP file: metadata.yaml's one ``relative_file_paths`` entry if metadata.yaml
    exists, else the directory's one ``*.mcap``."""
    bag = Path(bag_dir)
    if not (bag / METADATA_FILE).is_file():
        return only_mcap(bag)
    files = read_metadata(bag)["relative_file_paths"]
    if len(files) != 1 or not isinstance(files[0], str):
        raise BagError(f"{bag / METADATA_FILE}: expected one storage file, got {files}")
    path = bag / files[0]
    if not path.is_file():
        raise BagError(f"{path} (listed in {bag / METADATA_FILE}) does not exist")
    return path
