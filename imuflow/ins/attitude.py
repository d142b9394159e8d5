"""Attitude representations: quaternion, direction cosine matrix, Euler angles, rotation vector.

Conventions (imuflow, see CONTRIBUTING.md):

- A quaternion is ``[w, x, y, z]`` (scalar first, Hamilton product) and rotates body (FRD)
  vectors into the navigation frame (NED): ``v_n = q * v_b * conj(q)``.
- ``dcm`` is the matrix ``C_b^n`` of the same rotation, ``v_n = C_b^n @ v_b``.
- Euler angles are ``(roll, pitch, yaw)`` in rad, sequence Z-Y-X (aerospace):
  ``C_b^n = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.
- A rotation vector ``rv`` (rad) is the axis times the angle; ``rotvec_to_quat`` is the
  exponential map and ``quat_to_rotvec`` the logarithm (angle in [0, pi]).

Every function is vectorised over leading dimensions: a quaternion array has shape (..., 4),
a vector (..., 3), a DCM (..., 3, 3). Formulas follow Savage, "Strapdown Analytics" (2000),
chapter 3, and Groves, "Principles of GNSS, Inertial, and Multisensor Integrated Navigation
Systems" (2nd ed., 2013), section 2.2.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "skew",
    "quat_multiply",
    "quat_conjugate",
    "quat_normalize",
    "quat_rotate",
    "quat_to_dcm",
    "dcm_to_quat",
    "euler_to_quat",
    "quat_to_euler",
    "euler_to_dcm",
    "dcm_to_euler",
    "rotvec_to_quat",
    "quat_to_rotvec",
    "rotvec_to_dcm",
    "dcm_to_rotvec",
    "quat_angle",
]


def _vec3(v, name):
    v = np.asarray(v, dtype=float)
    if v.shape[-1:] != (3,):
        raise ValueError(f"{name} must have shape (..., 3), got {v.shape}")
    return v


def _quat(q, name="q"):
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (4,):
        raise ValueError(f"{name} must have shape (..., 4) as [w, x, y, z], got {q.shape}")
    return q


def skew(v):
    """Return the cross-product matrix ``[v x]`` (..., 3, 3) so that ``skew(a) @ b = a x b``."""
    v = _vec3(v, "v")
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2
    )


def quat_multiply(p, q):
    """Hamilton product ``p * q`` of quaternions [w, x, y, z] (..., 4).

    ``quat_multiply(q_b_n, q_c_b)`` composes rotations: first c->b, then b->n.
    """
    p = _quat(p, "p")
    q = _quat(q, "q")
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        -1,
    )


def quat_conjugate(q):
    """Conjugate (inverse of a unit quaternion) [w, -x, -y, -z]."""
    q = _quat(q)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q):
    """Unit quaternion with non-negative scalar part (..., 4)."""
    q = _quat(q)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n == 0):
        raise ValueError("q must not be the zero quaternion")
    q = q / n
    return np.where(q[..., :1] < 0, -q, q)


def quat_rotate(q, v):
    """Rotate body vectors ``v`` (..., 3) by ``q`` (body->NED): returns ``C_b^n v``."""
    q = _quat(q)
    v = _vec3(v, "v")
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_to_dcm(q):
    """DCM ``C_b^n`` (..., 3, 3) of the unit quaternion ``q`` (..., 4)."""
    q = _quat(q)
    w, x, y, z = np.moveaxis(q, -1, 0)
    ww, xx, yy, zz = w * w, x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    return np.stack(
        [
            np.stack([ww + xx - yy - zz, 2 * (xy - wz), 2 * (xz + wy)], -1),
            np.stack([2 * (xy + wz), ww - xx + yy - zz, 2 * (yz - wx)], -1),
            np.stack([2 * (xz - wy), 2 * (yz + wx), ww - xx - yy + zz], -1),
        ],
        -2,
    )


def dcm_to_quat(dcm):
    """Unit quaternion (..., 4), w >= 0, of a rotation matrix (..., 3, 3) (Shepperd's method)."""
    c = np.asarray(dcm, dtype=float)
    if c.shape[-2:] != (3, 3):
        raise ValueError(f"dcm must have shape (..., 3, 3), got {c.shape}")
    tr = c[..., 0, 0] + c[..., 1, 1] + c[..., 2, 2]
    # candidates 4*w^2, 4*x^2, 4*y^2, 4*z^2; pick the largest for numerical safety
    d = np.stack([tr, c[..., 0, 0], c[..., 1, 1], c[..., 2, 2]], -1)
    k = np.argmax(d, axis=-1)
    q = np.empty(c.shape[:-2] + (4,))
    s = np.sqrt(np.maximum(1.0 + 2.0 * np.take_along_axis(d, k[..., None], -1)[..., 0] - tr, 0.0))
    # s = 2*|component|
    m0, m1, m2, m3 = (k == 0), (k == 1), (k == 2), (k == 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = 0.5 / np.where(s == 0, 1.0, s)
        c21, c12 = c[..., 2, 1], c[..., 1, 2]
        c02, c20 = c[..., 0, 2], c[..., 2, 0]
        c10, c01 = c[..., 1, 0], c[..., 0, 1]
        q[..., 0] = np.select(
            [m0, m1, m2, m3], [0.5 * s, (c21 - c12) * r, (c02 - c20) * r, (c10 - c01) * r]
        )
        q[..., 1] = np.select(
            [m0, m1, m2, m3], [(c21 - c12) * r, 0.5 * s, (c01 + c10) * r, (c02 + c20) * r]
        )
        q[..., 2] = np.select(
            [m0, m1, m2, m3], [(c02 - c20) * r, (c01 + c10) * r, 0.5 * s, (c12 + c21) * r]
        )
        q[..., 3] = np.select(
            [m0, m1, m2, m3], [(c10 - c01) * r, (c02 + c20) * r, (c12 + c21) * r, 0.5 * s]
        )
    return quat_normalize(q)


def euler_to_quat(roll, pitch, yaw, *, nonnegative_w=True):
    """Quaternion (..., 4) from Z-Y-X Euler angles (rad), broadcast together.

    ``q = q_z(yaw) * q_y(pitch) * q_x(roll)`` with ``q_a(angle) = [cos(angle/2), sin(angle/2) a]``.
    ``nonnegative_w`` picks ``q`` or ``-q`` (the same rotation) so that ``w >= 0``; False keeps
    the sign of that half-angle product, which is continuous in the angles (it flips only
    where yaw or roll wraps at +-pi) and is what ``scipy``'s ``Rotation.from_euler("ZYX", ...)``
    gives with ``as_quat(canonical=False)``.
    """
    roll, pitch, yaw = np.broadcast_arrays(
        np.asarray(roll, float), np.asarray(pitch, float), np.asarray(yaw, float)
    )
    cr, sr = np.cos(0.5 * roll), np.sin(0.5 * roll)
    cp, sp = np.cos(0.5 * pitch), np.sin(0.5 * pitch)
    cy, sy = np.cos(0.5 * yaw), np.sin(0.5 * yaw)
    q = np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        -1,
    )
    return np.where(q[..., :1] < 0, -q, q) if nonnegative_w else q


def quat_to_euler(q):
    """Z-Y-X Euler angles ``[roll, pitch, yaw]`` (..., 3) in rad; yaw and roll in (-pi, pi]."""
    q = _quat(q)
    w, x, y, z = np.moveaxis(q, -1, 0)
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], -1)


def euler_to_dcm(roll, pitch, yaw):
    """DCM ``C_b^n = Rz(yaw) Ry(pitch) Rx(roll)`` (..., 3, 3) from Euler angles (rad)."""
    roll, pitch, yaw = np.broadcast_arrays(
        np.asarray(roll, float), np.asarray(pitch, float), np.asarray(yaw, float)
    )
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.stack(
        [
            np.stack([cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy], -1),
            np.stack([cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy], -1),
            np.stack([-sp, sr * cp, cr * cp], -1),
        ],
        -2,
    )


def dcm_to_euler(dcm):
    """Z-Y-X Euler angles ``[roll, pitch, yaw]`` (..., 3) in rad of ``C_b^n``."""
    c = np.asarray(dcm, dtype=float)
    if c.shape[-2:] != (3, 3):
        raise ValueError(f"dcm must have shape (..., 3, 3), got {c.shape}")
    roll = np.arctan2(c[..., 2, 1], c[..., 2, 2])
    pitch = np.arcsin(np.clip(-c[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(c[..., 1, 0], c[..., 0, 0])
    return np.stack([roll, pitch, yaw], -1)


def rotvec_to_quat(rv):
    """Exponential map: unit quaternion (..., 4) of the rotation vector ``rv`` (..., 3) in rad."""
    rv = _vec3(rv, "rv")
    a2 = np.sum(rv * rv, axis=-1)
    a = np.sqrt(a2)
    small = a < 1e-4
    # Taylor series below 1e-4 rad keeps full double precision
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(small, 0.5 - a2 / 48.0, np.sin(0.5 * a) / np.where(small, 1.0, a))
    w = np.where(small, 1.0 - a2 / 8.0 + a2 * a2 / 384.0, np.cos(0.5 * a))
    return np.concatenate([w[..., None], k[..., None] * rv], -1)


def quat_to_rotvec(q):
    """Logarithm: rotation vector (..., 3) in rad, angle in [0, pi], of the quaternion ``q``."""
    q = _quat(q)
    q = np.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1)
    w = q[..., 0]
    angle = 2.0 * np.arctan2(s, w)
    small = s < 1e-8
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(small, 2.0 / np.where(w == 0, 1.0, w), angle / np.where(small, 1.0, s))
    return k[..., None] * v


def rotvec_to_dcm(rv):
    """Rotation matrix (..., 3, 3) of the rotation vector ``rv`` (..., 3) in rad (Rodrigues)."""
    return quat_to_dcm(rotvec_to_quat(rv))


def dcm_to_rotvec(dcm):
    """Rotation vector (..., 3) in rad of a rotation matrix (..., 3, 3)."""
    return quat_to_rotvec(dcm_to_quat(dcm))


def quat_angle(p, q):
    """Angle (rad, in [0, pi]) of the rotation between attitudes ``p`` and ``q`` (..., 4)."""
    d = quat_multiply(p, quat_conjugate(q))
    return np.linalg.norm(quat_to_rotvec(d), axis=-1)
