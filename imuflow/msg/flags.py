"""The bit flags of the schemas, read from the generated descriptors (not typed again here).

``SampleFlag`` (``imu.proto``) marks IMU samples: ``CLIPPED``, ``REPAIRED``, ``AFTER_GAP``.
``NavFlag`` (``nav.proto``) marks navigation rows: ``GNSS_OUTAGE``, ``GNSS_UPDATE``,
``ALIGNING``. Member names drop the enum's prefix (``SAMPLE_CLIPPED`` -> ``CLIPPED``).
"""

from __future__ import annotations

from enum import IntFlag

from imuflow.v1 import imu_pb2, nav_pb2

__all__ = ["SampleFlag", "NavFlag"]


def _flags(name: str, module, prefix: str) -> type[IntFlag]:
    values = module.DESCRIPTOR.enum_types_by_name[name].values
    return IntFlag(name, {v.name.removeprefix(prefix): v.number for v in values})


SampleFlag = _flags("SampleFlag", imu_pb2, "SAMPLE_")
NavFlag = _flags("NavFlag", nav_pb2, "NAV_")
