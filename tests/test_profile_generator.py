"""The firmware profile generator: closed-form trajectories that respect their limits."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rigctl.sim.twin.profile_generator import RECTANGULAR, STEP, TRAPEZOIDAL, TRIANGULAR, plan_profile

finite = st.floats(-5000, 5000, allow_nan=False)


@given(finite, st.floats(-3000, 3000), finite, st.floats(10, 3000), st.floats(10, 30000))
def test_trapezoids_end_at_rest_at_the_goal_within_their_limits(p0, v0, goal, vmax, amax):
    prof = plan_profile(0.0, p0, v0, goal, vmax, amax)
    t = np.linspace(0, prof.end, 400)
    pv = np.array([prof.at(x) for x in t])
    p, v = pv[:, 0], pv[:, 1]
    assert prof.at(prof.end + 1) == (goal, 0.0)
    assert p[-1] == pytest.approx(goal, abs=1e-6 * max(1, abs(goal)) + 1e-6)
    assert np.all(np.abs(v) <= max(vmax, abs(v0)) * (1 + 1e-9) + 1e-9)
    # continuity of position (no jumps) and bounded acceleration
    dt = t[1] - t[0] if len(t) > 1 else 1
    if prof.end > 0:
        assert np.all(np.abs(np.diff(v)) <= amax * dt * (1 + 1e-6) + 1e-6)
        assert np.all(np.abs(np.diff(p)) <= max(vmax, abs(v0)) * dt * (1 + 1e-6) + 1e-6)


def test_kinds():
    assert plan_profile(0, 0, 0, 100, 0, 0).kind == STEP
    assert plan_profile(0, 0, 0, 100, 50, 0).kind == RECTANGULAR
    assert plan_profile(0, 0, 0, 100, 50, 1000).kind == TRAPEZOIDAL
    assert plan_profile(0, 0, 0, 100, 5000, 1000).kind == TRIANGULAR


def test_replanning_against_the_motion_brakes_first():
    prof = plan_profile(0.0, 0.0, 100.0, -50.0, 200.0, 400.0)
    # moving at +100 with 400/s²: 0.25 s and 12.5 units to stop, then back to -50
    p, v = prof.at(0.25)
    assert v == pytest.approx(0.0, abs=1e-9) and p == pytest.approx(12.5)
    assert prof.at(prof.end) == (-50.0, 0.0)


def test_time_based_profile_takes_the_given_time():
    prof = plan_profile(1.0, 0.0, 0.0, 300.0, 0, 0, time_based=True, move_time=0.6, accel_time=0.2)
    assert prof.end == pytest.approx(1.6)
    assert prof.at(1.3)[1] == pytest.approx(300 / 0.4)  # cruise velocity Δ/(t3 - t1)
