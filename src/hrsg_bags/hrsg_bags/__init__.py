"""hrsg_bags: rosbag2 (metadata v9, MCAP) bags of the hrsg graph; pure I/O, no rclpy.

Read a bag with :func:`messages` (streaming, ``(topic, BagMessage)`` in log-time order), write one
with :class:`BagWriter`, check it with :func:`read_metadata`, restore a cut-short one with
:func:`recover`; every fault is a one-line :class:`BagError`. The rest lives in the modules:
:mod:`~hrsg_bags.schemas` (definitions, hashes, QoS), :mod:`~hrsg_bags.reader` (whole-bag
readers), :mod:`~hrsg_bags.provenance`, :mod:`~hrsg_bags.compare`, :mod:`~hrsg_bags.cdr`;
``python -m hrsg_bags {info,recover} DIR``. The recorder node is :mod:`hrsg_recorder`.
"""
from hrsg_bags.errors import BagError
from hrsg_bags.metadata import read_metadata
from hrsg_bags.reader import BagMessage, messages
from hrsg_bags.recover import recover
from hrsg_bags.writer import BagWriter

__all__ = ["BagError", "BagMessage", "BagWriter", "messages", "read_metadata", "recover"]
