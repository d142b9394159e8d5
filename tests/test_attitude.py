"""Attitude representations against scipy.spatial.transform.Rotation (an independent library)."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from imuflow.ins import attitude as at


@pytest.fixture(scope="module")
def rot():
    return Rotation.random(500, random_state=7)


def test_quat_to_dcm_matches_scipy(rot):
    q = rot.as_quat(scalar_first=True)
    np.testing.assert_allclose(at.quat_to_dcm(q), rot.as_matrix(), atol=1e-14)


def test_dcm_to_quat_round_trip_and_sign(rot):
    q = at.dcm_to_quat(rot.as_matrix())
    assert np.all(q[:, 0] >= 0)
    np.testing.assert_allclose(at.quat_angle(q, rot.as_quat(scalar_first=True)), 0, atol=1e-12)


def test_dcm_to_quat_half_turns():
    # trace = -1: the branch where w = 0 must not divide by zero
    for axis in np.eye(3):
        c = Rotation.from_rotvec(math.pi * axis).as_matrix()
        q = at.dcm_to_quat(c)
        np.testing.assert_allclose(at.quat_to_dcm(q), c, atol=1e-14)


def test_euler_zyx_matches_scipy_intrinsic_ZYX(rot):
    ypr = rot.as_euler("ZYX")
    e = at.quat_to_euler(rot.as_quat(scalar_first=True))
    np.testing.assert_allclose(e, ypr[:, ::-1], atol=1e-12)
    np.testing.assert_allclose(at.euler_to_dcm(e[:, 0], e[:, 1], e[:, 2]), rot.as_matrix(),
                               atol=1e-13)
    np.testing.assert_allclose(at.quat_to_dcm(at.euler_to_quat(e[:, 0], e[:, 1], e[:, 2])),
                               rot.as_matrix(), atol=1e-13)
    np.testing.assert_allclose(at.dcm_to_euler(rot.as_matrix()), e, atol=1e-12)


def test_euler_to_quat_sign_choice_matches_scipy(rot):
    ypr = rot.as_euler("ZYX")
    roll, pitch, yaw = ypr[:, 2], ypr[:, 1], ypr[:, 0]
    q = at.euler_to_quat(roll, pitch, yaw, nonnegative_w=False)
    # scipy composes the same elementary half-angle quaternions and keeps their product's sign
    ref = Rotation.from_euler("ZYX", ypr).as_quat(canonical=False, scalar_first=True)
    np.testing.assert_allclose(q, ref, atol=1e-15)
    assert np.any(q[:, 0] < 0)          # the random set reaches both signs of w
    q_pos = at.euler_to_quat(roll, pitch, yaw)
    assert np.all(q_pos[:, 0] >= 0)
    np.testing.assert_allclose(q_pos, np.where(ref[:, :1] < 0, -ref, ref), atol=1e-15)


def test_rotvec_exp_log_match_scipy(rot):
    rv = rot.as_rotvec()
    q = at.rotvec_to_quat(rv)
    np.testing.assert_allclose(at.quat_angle(q, rot.as_quat(scalar_first=True)), 0, atol=1e-12)
    np.testing.assert_allclose(at.quat_to_rotvec(rot.as_quat(scalar_first=True)), rv, atol=1e-12)
    np.testing.assert_allclose(at.rotvec_to_dcm(rv), rot.as_matrix(), atol=1e-14)
    np.testing.assert_allclose(at.dcm_to_rotvec(rot.as_matrix()), rv, atol=1e-12)


def test_rotvec_small_angles_keep_precision():
    rv = np.array([[1e-9, -2e-9, 3e-10], [1e-5, 2e-5, -3e-5], [0.0, 0.0, 0.0]])
    ref = Rotation.from_rotvec(rv).as_quat(scalar_first=True)
    np.testing.assert_allclose(at.rotvec_to_quat(rv), ref, atol=1e-17, rtol=1e-12)
    np.testing.assert_allclose(at.quat_to_rotvec(ref), rv, atol=1e-20, rtol=1e-9)


def test_multiply_composes_like_matrices(rot):
    p = rot.as_quat(scalar_first=True)
    q = p[::-1]
    np.testing.assert_allclose(at.quat_to_dcm(at.quat_multiply(p, q)),
                               rot.as_matrix() @ rot[::-1].as_matrix(), atol=1e-14)
    ident = at.quat_multiply(p, at.quat_conjugate(p))
    np.testing.assert_allclose(ident, np.tile([1.0, 0, 0, 0], (len(p), 1)), atol=1e-15)


def test_rotate_and_skew(rot):
    v = np.random.default_rng(1).normal(size=(len(rot), 3))
    np.testing.assert_allclose(at.quat_rotate(rot.as_quat(scalar_first=True), v), rot.apply(v),
                               atol=1e-14)
    a, b = v[:10], v[10:20]
    np.testing.assert_allclose(np.einsum("nij,nj->ni", at.skew(a), b), np.cross(a, b), atol=1e-15)


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match=r"\[w, x, y, z\]"):
        at.quat_to_dcm(np.zeros(3))
    with pytest.raises(ValueError):
        at.dcm_to_quat(np.eye(2))
    with pytest.raises(ValueError):
        at.quat_normalize([0.0, 0, 0, 0])
