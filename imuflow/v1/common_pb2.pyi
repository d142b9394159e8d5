from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class AltitudeDatum(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    ALT_ELLIPSOID: _ClassVar[AltitudeDatum]
    ALT_MSL: _ClassVar[AltitudeDatum]
ALT_ELLIPSOID: AltitudeDatum
ALT_MSL: AltitudeDatum

class EndOfStream(_message.Message):
    __slots__ = ("messages", "samples", "reason", "tag")
    MESSAGES_FIELD_NUMBER: _ClassVar[int]
    SAMPLES_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    TAG_FIELD_NUMBER: _ClassVar[int]
    messages: int
    samples: int
    reason: str
    tag: bytes
    def __init__(self, messages: _Optional[int] = ..., samples: _Optional[int] = ..., reason: _Optional[str] = ..., tag: _Optional[bytes] = ...) -> None: ...

class Header(_message.Message):
    __slots__ = ("schema_version", "seq", "node", "incarnation", "publish_time_ns", "eos", "watermark_ns")
    SCHEMA_VERSION_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    NODE_FIELD_NUMBER: _ClassVar[int]
    INCARNATION_FIELD_NUMBER: _ClassVar[int]
    PUBLISH_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    EOS_FIELD_NUMBER: _ClassVar[int]
    WATERMARK_NS_FIELD_NUMBER: _ClassVar[int]
    schema_version: int
    seq: int
    node: str
    incarnation: int
    publish_time_ns: int
    eos: EndOfStream
    watermark_ns: int
    def __init__(self, schema_version: _Optional[int] = ..., seq: _Optional[int] = ..., node: _Optional[str] = ..., incarnation: _Optional[int] = ..., publish_time_ns: _Optional[int] = ..., eos: _Optional[_Union[EndOfStream, _Mapping]] = ..., watermark_ns: _Optional[int] = ...) -> None: ...
