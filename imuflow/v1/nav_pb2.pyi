from imuflow.v1 import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class NavFlag(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    NAV_OK: _ClassVar[NavFlag]
    NAV_GNSS_OUTAGE: _ClassVar[NavFlag]
    NAV_GNSS_UPDATE: _ClassVar[NavFlag]
    NAV_ALIGNING: _ClassVar[NavFlag]
NAV_OK: NavFlag
NAV_GNSS_OUTAGE: NavFlag
NAV_GNSS_UPDATE: NavFlag
NAV_ALIGNING: NavFlag

class NavState(_message.Message):
    __slots__ = ("header", "kind", "sensor_time_ns", "lat_deg", "lon_deg", "alt_m", "vel_n", "vel_e", "vel_d", "quat_w", "quat_x", "quat_y", "quat_z", "gyro_bias_x", "gyro_bias_y", "gyro_bias_z", "accel_bias_x", "accel_bias_y", "accel_bias_z", "std", "flags", "alt_datum")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    SENSOR_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    LAT_DEG_FIELD_NUMBER: _ClassVar[int]
    LON_DEG_FIELD_NUMBER: _ClassVar[int]
    ALT_M_FIELD_NUMBER: _ClassVar[int]
    VEL_N_FIELD_NUMBER: _ClassVar[int]
    VEL_E_FIELD_NUMBER: _ClassVar[int]
    VEL_D_FIELD_NUMBER: _ClassVar[int]
    QUAT_W_FIELD_NUMBER: _ClassVar[int]
    QUAT_X_FIELD_NUMBER: _ClassVar[int]
    QUAT_Y_FIELD_NUMBER: _ClassVar[int]
    QUAT_Z_FIELD_NUMBER: _ClassVar[int]
    GYRO_BIAS_X_FIELD_NUMBER: _ClassVar[int]
    GYRO_BIAS_Y_FIELD_NUMBER: _ClassVar[int]
    GYRO_BIAS_Z_FIELD_NUMBER: _ClassVar[int]
    ACCEL_BIAS_X_FIELD_NUMBER: _ClassVar[int]
    ACCEL_BIAS_Y_FIELD_NUMBER: _ClassVar[int]
    ACCEL_BIAS_Z_FIELD_NUMBER: _ClassVar[int]
    STD_FIELD_NUMBER: _ClassVar[int]
    FLAGS_FIELD_NUMBER: _ClassVar[int]
    ALT_DATUM_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    kind: str
    sensor_time_ns: _containers.RepeatedScalarFieldContainer[int]
    lat_deg: _containers.RepeatedScalarFieldContainer[float]
    lon_deg: _containers.RepeatedScalarFieldContainer[float]
    alt_m: _containers.RepeatedScalarFieldContainer[float]
    vel_n: _containers.RepeatedScalarFieldContainer[float]
    vel_e: _containers.RepeatedScalarFieldContainer[float]
    vel_d: _containers.RepeatedScalarFieldContainer[float]
    quat_w: _containers.RepeatedScalarFieldContainer[float]
    quat_x: _containers.RepeatedScalarFieldContainer[float]
    quat_y: _containers.RepeatedScalarFieldContainer[float]
    quat_z: _containers.RepeatedScalarFieldContainer[float]
    gyro_bias_x: _containers.RepeatedScalarFieldContainer[float]
    gyro_bias_y: _containers.RepeatedScalarFieldContainer[float]
    gyro_bias_z: _containers.RepeatedScalarFieldContainer[float]
    accel_bias_x: _containers.RepeatedScalarFieldContainer[float]
    accel_bias_y: _containers.RepeatedScalarFieldContainer[float]
    accel_bias_z: _containers.RepeatedScalarFieldContainer[float]
    std: _containers.RepeatedScalarFieldContainer[float]
    flags: _containers.RepeatedScalarFieldContainer[int]
    alt_datum: _common_pb2.AltitudeDatum
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., kind: _Optional[str] = ..., sensor_time_ns: _Optional[_Iterable[int]] = ..., lat_deg: _Optional[_Iterable[float]] = ..., lon_deg: _Optional[_Iterable[float]] = ..., alt_m: _Optional[_Iterable[float]] = ..., vel_n: _Optional[_Iterable[float]] = ..., vel_e: _Optional[_Iterable[float]] = ..., vel_d: _Optional[_Iterable[float]] = ..., quat_w: _Optional[_Iterable[float]] = ..., quat_x: _Optional[_Iterable[float]] = ..., quat_y: _Optional[_Iterable[float]] = ..., quat_z: _Optional[_Iterable[float]] = ..., gyro_bias_x: _Optional[_Iterable[float]] = ..., gyro_bias_y: _Optional[_Iterable[float]] = ..., gyro_bias_z: _Optional[_Iterable[float]] = ..., accel_bias_x: _Optional[_Iterable[float]] = ..., accel_bias_y: _Optional[_Iterable[float]] = ..., accel_bias_z: _Optional[_Iterable[float]] = ..., std: _Optional[_Iterable[float]] = ..., flags: _Optional[_Iterable[int]] = ..., alt_datum: _Optional[_Union[_common_pb2.AltitudeDatum, str]] = ...) -> None: ...
