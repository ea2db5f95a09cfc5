"""A decoder factory for the ``mcap`` library that decodes every topic of a ROS 2 bag.

::

    from mcap.reader import make_reader
    from ccrl_ros.bag.decoder import DecoderFactory

    with open('bag/bag.mcap', 'rb') as f:
        for schema, channel, message, msg in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            ...

``mcap-ros2-support``'s factory reads ``ros2msg`` schemas only, and its message-name check
(the ``rosidl_adapter`` it vendors) rejects a type named ``..._Event``: it cannot decode a
service event topic in any encoding, rosbag2's own included (docs/analysis.md, "Reading a
bag with other tools"). This factory hands every ``ros2msg`` schema to that factory and decodes
the ``ros2idl`` ones (the service events of a ccrl_ros bag) from the schema's own definition
with rosbags' CDR deserializer.
"""
from __future__ import annotations

from typing import Any, Callable

from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.records import Schema
from rosbags.typesys import Stores, get_typestore

from ccrl_ros.bag.types import types_from_msgdef

CDR = 'cdr'


class DecoderFactory(McapDecoderFactory):
    """Decodes CDR messages of ``ros2msg`` and ``ros2idl`` schemas (see the module)."""

    def __init__(self) -> None:
        from mcap_ros2.decoder import DecoderFactory as Ros2Factory
        self._ros2 = Ros2Factory()
        self._own: dict[int, Callable[[bytes], Any]] = {}

    def decoder_for(self, message_encoding: str, schema: Schema | None
                    ) -> Callable[[bytes], Any] | None:
        if message_encoding != CDR or schema is None or \
                schema.encoding not in ('ros2msg', 'ros2idl'):
            return None
        if schema.id in self._own:
            return self._own[schema.id]
        if schema.encoding == 'ros2msg':
            return self._ros2.decoder_for(message_encoding, schema)
        store = get_typestore(Stores.EMPTY)
        store.register(types_from_msgdef(schema.name, schema.data.decode()))
        name = schema.name

        def decode(data: bytes) -> Any:
            return store.deserialize_cdr(data, name)
        self._own[schema.id] = decode
        return decode
