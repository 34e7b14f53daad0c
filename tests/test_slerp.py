"""SLERP: both of the seed's forms, shortest path, precision against mpmath."""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from rigctl import quat
from strategies import unit_quats

mpmath.mp.dps = 50


def mp_slerp(q0, q1, t):
    """High-precision reference: the textbook formula evaluated with 50 digits."""
    a = [mpmath.mpf(float(x)) for x in q0]
    b = [mpmath.mpf(float(x)) for x in q1]
    dot = sum(x * y for x, y in zip(a, b))
    if dot < 0:
        b = [-x for x in b]
        dot = -dot
    diff = mpmath.sqrt(sum((y - x) ** 2 for x, y in zip(a, b)))
    summ = mpmath.sqrt(sum((y + x) ** 2 for x, y in zip(a, b)))
    omega = 2 * mpmath.atan2(diff, summ)
    t = mpmath.mpf(float(t))
    if omega == 0:
        return a
    w0 = mpmath.sin((1 - t) * omega) / mpmath.sin(omega)
    w1 = mpmath.sin(t * omega) / mpmath.sin(omega)
    return [w0 * x + w1 * y for x, y in zip(a, b)]


def mp_rotation_angle(q_float, q_ref):
    """Rotation angle between a float64 quaternion and a high-precision one, radians."""
    a = [mpmath.mpf(float(x)) for x in q_float]
    n = mpmath.sqrt(sum(x * x for x in a))
    a = [x / n for x in a]
    nr = mpmath.sqrt(sum(x * x for x in q_ref))
    b = [x / nr for x in q_ref]
    if sum(x * y for x, y in zip(a, b)) < 0:
        b = [-x for x in b]
    d = mpmath.sqrt(sum((x - y) ** 2 for x, y in zip(a, b)))
    return float(4 * mpmath.asin(d / 2))


def test_exact_at_zero_angle():
    q = quat.from_axis_angle([1, 2, 3], 0.8)
    out = quat.slerp(q, q, np.linspace(0, 1, 11))
    assert np.all(np.isfinite(out))
    np.testing.assert_array_equal(out, np.broadcast_to(q, out.shape))
    out = quat.slerp_power(q, q, np.linspace(0, 1, 11))
    np.testing.assert_allclose(out, np.broadcast_to(q, out.shape), atol=1e-16)


@pytest.mark.parametrize("angle", [1e-300, 1e-200, 1e-15, 1e-12, 1e-9, 1e-6, 1e-3, 0.5, 2.0])
@pytest.mark.parametrize("t", [0.0, 1e-7, 0.25, 0.5, 0.9, 1.0])
def test_precision_against_mpmath(angle, t):
    q0 = quat.from_axis_angle([0.3, -0.5, 0.8], 1.234)
    q1 = quat.multiply(q0, quat.from_axis_angle([1.0, 0.2, -0.4], angle))
    ref = mp_slerp(q0, q1, t)
    assert mp_rotation_angle(quat.slerp(q0, q1, t), ref) <= 1e-15
    assert mp_rotation_angle(quat.slerp_power(q0, q1, t), ref) <= 1e-15


@pytest.mark.parametrize("gap", [1e-9, 1e-6, 1e-3])
@pytest.mark.parametrize("t", [0.1, 0.5, 0.9])
def test_precision_near_half_turn(gap, t):
    """Rotation angle between the ends near π (4-vector angle near π/2)."""
    q0 = quat.from_axis_angle([0.0, 0.0, 1.0], 0.3)
    q1 = quat.multiply(q0, quat.from_axis_angle([0.6, 0.0, 0.8], math.pi - gap))
    ref = mp_slerp(q0, q1, t)
    assert mp_rotation_angle(quat.slerp(q0, q1, t), ref) <= 1e-15
    assert mp_rotation_angle(quat.slerp_power(q0, q1, t), ref) <= 2e-15


@given(unit_quats(), unit_quats(), st.floats(0, 1))
def test_two_forms_agree(q0, q1, t):
    a = quat.slerp(q0, q1, t)
    b = quat.slerp_power(q0, q1, t)
    assert quat.angle_between(a, b) <= 1e-12


@given(unit_quats(), unit_quats())
def test_endpoints(q0, q1):
    out = quat.slerp(q0, q1, np.array([0.0, 1.0]))
    np.testing.assert_allclose(out[0], q0, atol=1e-15)
    assert quat.angle_between(out[1], q1) <= 1e-12


@given(unit_quats(), unit_quats(), st.floats(0, 1))
def test_sign_invariance_shortest_path(q0, q1, t):
    a = quat.slerp(q0, q1, t)
    b = quat.slerp(q0, -q1, t)
    np.testing.assert_allclose(a, b, atol=1e-15)
    c = quat.slerp(-q0, q1, t)
    assert quat.angle_between(a, c) <= 1e-12
    # and the path is never longer than half a turn
    assert quat.angle_between(q0, a) <= quat.angle_between(q0, q1) + 1e-12


@given(unit_quats(), unit_quats())
def test_constant_angular_speed(q0, q1):
    t = np.linspace(0.0, 1.0, 33)
    out = quat.slerp(q0, q1, t)
    steps = quat.angle_between(out[:-1], out[1:])
    total = quat.angle_between(q0, q1)
    np.testing.assert_allclose(steps, total / 32, atol=1e-12)


def test_broadcasting_over_t_and_pairs():
    rng = np.random.default_rng(0)
    q0 = quat.normalize(rng.normal(size=(6, 4)))
    q1 = quat.normalize(rng.normal(size=(6, 4)))
    t = rng.uniform(size=6)
    pairwise = quat.slerp(q0, q1, t)
    assert pairwise.shape == (6, 4)
    for i in range(6):
        np.testing.assert_allclose(pairwise[i], quat.slerp(q0[i], q1[i], t[i]), atol=1e-15)
    grid = quat.slerp(q0[:, None], q1[:, None], np.linspace(0, 1, 5))
    assert grid.shape == (6, 5, 4)


def test_matches_scipy_slerp():
    rng = np.random.default_rng(4)
    key = quat.normalize(rng.normal(size=(2, 4)))
    t = np.linspace(0, 1, 101)
    ref = quat.from_xyzw(Slerp([0, 1], Rotation.from_quat(quat.to_xyzw(key)))(t).as_quat())
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", quat.slerp(key[0], key[1], t), ref)), 1.0, atol=1e-13)
