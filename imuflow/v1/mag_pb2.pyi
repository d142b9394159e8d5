from imuflow.v1 import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class MagBatch(_message.Message):
    __slots__ = ("header", "sensor_id", "frame", "nominal_rate_hz", "sensor_time_ns", "mag_x", "mag_y", "mag_z", "flags")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SENSOR_ID_FIELD_NUMBER: _ClassVar[int]
    FRAME_FIELD_NUMBER: _ClassVar[int]
    NOMINAL_RATE_HZ_FIELD_NUMBER: _ClassVar[int]
    SENSOR_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    MAG_X_FIELD_NUMBER: _ClassVar[int]
    MAG_Y_FIELD_NUMBER: _ClassVar[int]
    MAG_Z_FIELD_NUMBER: _ClassVar[int]
    FLAGS_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    sensor_id: str
    frame: str
    nominal_rate_hz: float
    sensor_time_ns: _containers.RepeatedScalarFieldContainer[int]
    mag_x: _containers.RepeatedScalarFieldContainer[float]
    mag_y: _containers.RepeatedScalarFieldContainer[float]
    mag_z: _containers.RepeatedScalarFieldContainer[float]
    flags: _containers.RepeatedScalarFieldContainer[int]
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., sensor_id: _Optional[str] = ..., frame: _Optional[str] = ..., nominal_rate_hz: _Optional[float] = ..., sensor_time_ns: _Optional[_Iterable[int]] = ..., mag_x: _Optional[_Iterable[float]] = ..., mag_y: _Optional[_Iterable[float]] = ..., mag_z: _Optional[_Iterable[float]] = ..., flags: _Optional[_Iterable[int]] = ...) -> None: ...
