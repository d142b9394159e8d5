from imuflow.v1 import common_pb2 as _common_pb2
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Clock(_message.Message):
    __slots__ = ("header", "time_ns", "speed", "paused")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    TIME_NS_FIELD_NUMBER: _ClassVar[int]
    SPEED_FIELD_NUMBER: _ClassVar[int]
    PAUSED_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    time_ns: int
    speed: float
    paused: bool
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., time_ns: _Optional[int] = ..., speed: _Optional[float] = ..., paused: _Optional[bool] = ...) -> None: ...
