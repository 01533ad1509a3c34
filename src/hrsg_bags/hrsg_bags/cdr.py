"""Deterministic CDR bytes of rclpy messages, for bags whose bytes must not depend on the run."""
from __future__ import annotations

from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from hrsg_bags.errors import BagError
from hrsg_bags.schemas import message_definition, message_type_name, normalize_type_name


class DeterministicCdr:
    """CDR bytes of rclpy messages with zeroed alignment padding (``rosbags`` serializer).

    Types are registered from :func:`hrsg_bags.schemas.message_definition`, i.e. the schema
    text the bag stores, so the bytes are exactly what that schema describes. Supports messages
    whose fields are primitives, strings and nested messages (every hrsg_msgs type).
    """

    def __init__(self) -> None:
        self._store = get_typestore(Stores.EMPTY)
        self._registered: set[str] = set()

    def _ensure(self, type_name: str) -> None:
        if type_name in self._registered:
            return

        self._store.register(get_types_from_msg(message_definition(type_name), type_name))
        self._registered.add(type_name)

    def _build(self, type_name: str, msg: Any) -> Any:
        cls = self._store.types[type_name]
        kwargs: dict[str, Any] = {}
        for name, typ in msg.get_fields_and_field_types().items():
            value = getattr(msg, name)
            if hasattr(value, "get_fields_and_field_types"):
                kwargs[name] = self._build(normalize_type_name(typ), value)
            elif isinstance(value, (bool, int, float, str)):
                kwargs[name] = value
            else:
                raise BagError(f"{type_name}.{name}: field type {typ} is not supported by "
                               "DeterministicCdr (primitives, strings, nested messages only)")
        return cls(**kwargs)

    def serialize(self, msg: Any) -> bytes:
        """The CDR payload (little-endian, 4-byte encapsulation header) of an rclpy message."""
        type_name = message_type_name(msg)
        self._ensure(type_name)
        return bytes(self._store.serialize_cdr(self._build(type_name, msg), type_name))
