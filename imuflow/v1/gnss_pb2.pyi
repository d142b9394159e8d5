from imuflow.v1 import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class GnssFix(_message.Message):
    __slots__ = ("header", "sensor_id", "sensor_time_ns", "lat_deg", "lon_deg", "alt_m", "vel_n", "vel_e", "vel_d", "h_acc_m", "v_acc_m", "s_acc_mps", "fix_type", "num_sats", "fallback", "alt_datum", "geoid_height_m", "hdop", "vdop")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SENSOR_ID_FIELD_NUMBER: _ClassVar[int]
    SENSOR_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    LAT_DEG_FIELD_NUMBER: _ClassVar[int]
    LON_DEG_FIELD_NUMBER: _ClassVar[int]
    ALT_M_FIELD_NUMBER: _ClassVar[int]
    VEL_N_FIELD_NUMBER: _ClassVar[int]
    VEL_E_FIELD_NUMBER: _ClassVar[int]
    VEL_D_FIELD_NUMBER: _ClassVar[int]
    H_ACC_M_FIELD_NUMBER: _ClassVar[int]
    V_ACC_M_FIELD_NUMBER: _ClassVar[int]
    S_ACC_MPS_FIELD_NUMBER: _ClassVar[int]
    FIX_TYPE_FIELD_NUMBER: _ClassVar[int]
    NUM_SATS_FIELD_NUMBER: _ClassVar[int]
    FALLBACK_FIELD_NUMBER: _ClassVar[int]
    ALT_DATUM_FIELD_NUMBER: _ClassVar[int]
    GEOID_HEIGHT_M_FIELD_NUMBER: _ClassVar[int]
    HDOP_FIELD_NUMBER: _ClassVar[int]
    VDOP_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    sensor_id: str
    sensor_time_ns: _containers.RepeatedScalarFieldContainer[int]
    lat_deg: _containers.RepeatedScalarFieldContainer[float]
    lon_deg: _containers.RepeatedScalarFieldContainer[float]
    alt_m: _containers.RepeatedScalarFieldContainer[float]
    vel_n: _containers.RepeatedScalarFieldContainer[float]
    vel_e: _containers.RepeatedScalarFieldContainer[float]
    vel_d: _containers.RepeatedScalarFieldContainer[float]
    h_acc_m: _containers.RepeatedScalarFieldContainer[float]
    v_acc_m: _containers.RepeatedScalarFieldContainer[float]
    s_acc_mps: _containers.RepeatedScalarFieldContainer[float]
    fix_type: _containers.RepeatedScalarFieldContainer[int]
    num_sats: _containers.RepeatedScalarFieldContainer[int]
    fallback: bool
    alt_datum: _common_pb2.AltitudeDatum
    geoid_height_m: _containers.RepeatedScalarFieldContainer[float]
    hdop: _containers.RepeatedScalarFieldContainer[float]
    vdop: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., sensor_id: _Optional[str] = ..., sensor_time_ns: _Optional[_Iterable[int]] = ..., lat_deg: _Optional[_Iterable[float]] = ..., lon_deg: _Optional[_Iterable[float]] = ..., alt_m: _Optional[_Iterable[float]] = ..., vel_n: _Optional[_Iterable[float]] = ..., vel_e: _Optional[_Iterable[float]] = ..., vel_d: _Optional[_Iterable[float]] = ..., h_acc_m: _Optional[_Iterable[float]] = ..., v_acc_m: _Optional[_Iterable[float]] = ..., s_acc_mps: _Optional[_Iterable[float]] = ..., fix_type: _Optional[_Iterable[int]] = ..., num_sats: _Optional[_Iterable[int]] = ..., fallback: _Optional[bool] = ..., alt_datum: _Optional[_Union[_common_pb2.AltitudeDatum, str]] = ..., geoid_height_m: _Optional[_Iterable[float]] = ..., hdop: _Optional[_Iterable[float]] = ..., vdop: _Optional[_Iterable[float]] = ...) -> None: ...
