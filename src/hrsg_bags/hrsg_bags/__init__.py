"""hrsg_bags: rosbag2 (metadata v9, MCAP) bags of the hrsg graph.

Modules: :mod:`~hrsg_bags.errors`, :mod:`~hrsg_bags.schemas` (definitions, hashes, QoS),
:mod:`~hrsg_bags.metadata`, :mod:`~hrsg_bags.writer`, :mod:`~hrsg_bags.reader`,
:mod:`~hrsg_bags.recover`, :mod:`~hrsg_bags.provenance`, the recorder node
:mod:`~hrsg_bags.recorder`; ``python -m hrsg_bags {info,recover} DIR``. The names below are
re-exported from them.
"""
from hrsg_bags.errors import RECOVER_COMMAND, BagError
from hrsg_bags.metadata import METADATA_FILE, read_metadata
from hrsg_bags.reader import (
    BagMessage,
    mcap_channels,
    read_bag_mcap,
    read_bag_rosbags,
    readers_agree,
    ros_message_to_dict,
    to_plain,
)
from hrsg_bags.recover import RecoveryReport, recover
from hrsg_bags.schemas import (
    HRSG_TOPIC_TYPES,
    OfferedQos,
    TopicSpec,
    interface_file,
    message_definition,
    message_type_name,
    normalize_type_name,
    qos_profiles_from_yaml,
    qos_profiles_to_yaml,
    stamp_field,
    type_description_hash,
)
from hrsg_bags.writer import DEFAULT_CHUNK_SIZE_BYTES, BagSummary, BagWriter, write_bag

__all__ = [
    "DEFAULT_CHUNK_SIZE_BYTES", "HRSG_TOPIC_TYPES", "METADATA_FILE", "RECOVER_COMMAND",
    "BagError", "BagMessage", "BagSummary", "BagWriter", "OfferedQos", "RecoveryReport",
    "TopicSpec", "interface_file", "mcap_channels", "message_definition", "message_type_name",
    "normalize_type_name", "qos_profiles_from_yaml", "qos_profiles_to_yaml", "read_bag_mcap",
    "read_bag_rosbags", "read_metadata", "readers_agree", "recover", "ros_message_to_dict",
    "stamp_field", "to_plain", "type_description_hash", "write_bag",
]
