"""Messages: the one home of the schemas' codecs and of every message <-> library adapter.

- :mod:`imuflow.msg.codec`: protobuf bytes <-> :class:`~imuflow.msg.codec.Message` (numpy
  arrays for the packed fields), derived from the descriptors of ``schemas/imuflow/v1``;
- :mod:`imuflow.msg.flags`: the schemas' bit flags (``SampleFlag``, ``NavFlag``);
- :mod:`imuflow.msg.imu`, :mod:`~imuflow.msg.gnss`, :mod:`~imuflow.msg.nav`,
  :mod:`~imuflow.msg.allan`: each message kind <-> the library value it carries.

Layering: ``codec`` and ``flags`` import only the generated ``imuflow.v1`` modules, so any
layer may use them; the adapters import the library's value types. ``io/``, ``stages/``,
``runtime/`` and ``services/`` import from here; nothing here imports them.
"""

from imuflow.msg.codec import (MESSAGE_TYPES, SCHEMA_VERSION, Codec, CodecError, EndOfStream, Header,
                               Message, codec, file_descriptor_set)

__all__ = ["MESSAGE_TYPES", "SCHEMA_VERSION", "Codec", "CodecError", "EndOfStream", "Header",
           "Message", "codec", "file_descriptor_set"]
