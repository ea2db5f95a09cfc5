"""A decoder factory for the ``mcap`` library that decodes every topic of a ROS 2 bag.

``make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()`` decodes
each CDR message from its schema's own definition (``ros2msg`` or ``ros2idl``) with rosbags'
deserializer. mcap-ros2-support's factory reads ``ros2msg`` only and rejects a type named
``..._Event`` in any encoding, so it cannot decode the service event topics this one does.
The rest of this documentation: ``docs/analysis.md``, "Reading a bag with other tools".
"""
from __future__ import annotations

from typing import Any, Callable

from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.records import Schema
from rosbags.typesys import Stores, get_typestore

from ccrl_ros.bag.types import types_from_msgdef

CDR = 'cdr'
ENCODINGS = ('ros2msg', 'ros2idl')


class DecoderFactory(McapDecoderFactory):
    """Decodes CDR messages of ``ros2msg`` and ``ros2idl`` schemas (see the module)."""

    def __init__(self) -> None:
        self._decoders: dict[int, Callable[[bytes], Any]] = {}

    def decoder_for(self, message_encoding: str, schema: Schema | None
                    ) -> Callable[[bytes], Any] | None:
        if message_encoding != CDR or schema is None or schema.encoding not in ENCODINGS:
            return None
        if schema.id not in self._decoders:
            store = get_typestore(Stores.EMPTY)
            store.register(types_from_msgdef(schema.name, schema.data.decode()))
            name = schema.name

            def decode(data: bytes) -> Any:
                return store.deserialize_cdr(data, name)
            self._decoders[schema.id] = decode
        return self._decoders[schema.id]
