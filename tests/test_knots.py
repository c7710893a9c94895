"""knots.along: the configurations between knots that the clearance checks visit."""

import numpy as np
import pinocchio as pin
import pytest

from planner_core.knots import along


@pytest.fixture(scope="module")
def humanoid():
    return pin.buildSampleModelHumanoid()     # free-flyer base: interpolation on SE(3) too


def test_samples_every_interval_at_most_the_spacing_apart_and_none_across_an_impact(humanoid):
    t = np.array([0.0, 0.06, 0.06, 0.10])     # knots 1 and 2 at the same time: an impact
    q = np.array([pin.randomConfiguration(humanoid, -np.ones(humanoid.nq), np.ones(humanoid.nq)) for _ in t])
    samples = list(along(humanoid, t, q, spacing=0.02))
    times = [time for time, _ in samples]
    assert times == pytest.approx([0.0, 0.02, 0.04, 0.06, 0.06, 0.08, 0.10], abs=1e-12)
    for k, index in ((0, 0), (1, 3), (2, 4), (3, 6)):
        np.testing.assert_array_equal(samples[index][1], q[k])


def test_between_knots_the_robot_moves_at_the_constant_velocity_of_the_interval(humanoid):
    q0 = pin.neutral(humanoid)
    v = np.linspace(-1.0, 1.0, humanoid.nv)   # rad/s and m/s, the base twist included
    dt = 0.06
    q1 = pin.integrate(humanoid, q0, v * dt)
    samples = list(along(humanoid, np.array([0.0, dt]), np.array([q0, q1]), spacing=0.02))
    assert len(samples) == 4
    for time, configuration in samples:
        expected = pin.integrate(humanoid, q0, v * time)      # symplectic Euler: q(t) = q0 ⊕ v t
        np.testing.assert_allclose(pin.difference(humanoid, expected, configuration), 0.0, atol=1e-12)
