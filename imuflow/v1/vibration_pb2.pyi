from imuflow.v1 import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class SpectrumPeaks(_message.Message):
    __slots__ = ("header", "sensor_id", "estimate_time_ns", "resolution_hz", "span_s", "axis", "frequency_hz", "amplitude")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SENSOR_ID_FIELD_NUMBER: _ClassVar[int]
    ESTIMATE_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    RESOLUTION_HZ_FIELD_NUMBER: _ClassVar[int]
    SPAN_S_FIELD_NUMBER: _ClassVar[int]
    AXIS_FIELD_NUMBER: _ClassVar[int]
    FREQUENCY_HZ_FIELD_NUMBER: _ClassVar[int]
    AMPLITUDE_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    sensor_id: str
    estimate_time_ns: int
    resolution_hz: float
    span_s: float
    axis: _containers.RepeatedScalarFieldContainer[int]
    frequency_hz: _containers.RepeatedScalarFieldContainer[float]
    amplitude: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., sensor_id: _Optional[str] = ..., estimate_time_ns: _Optional[int] = ..., resolution_hz: _Optional[float] = ..., span_s: _Optional[float] = ..., axis: _Optional[_Iterable[int]] = ..., frequency_hz: _Optional[_Iterable[float]] = ..., amplitude: _Optional[_Iterable[float]] = ...) -> None: ...

class RotorSpeed(_message.Message):
    __slots__ = ("header", "source", "sensor_time_ns", "frequency_hz")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SOURCE_FIELD_NUMBER: _ClassVar[int]
    SENSOR_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    FREQUENCY_HZ_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    source: str
    sensor_time_ns: _containers.RepeatedScalarFieldContainer[int]
    frequency_hz: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., source: _Optional[str] = ..., sensor_time_ns: _Optional[_Iterable[int]] = ..., frequency_hz: _Optional[_Iterable[float]] = ...) -> None: ...
