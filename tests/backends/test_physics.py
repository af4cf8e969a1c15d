"""The shared physics: drag constants, the two free-flight integrators, the rolled speed.

Truths used: the drag formula written out, an independent tolerance-1e-11 time-domain
integration (scipy's DOP853 with a plane event), the drag-free parabola, and the two
integrators of the same ODE against each other.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from kickctl.backends.physics import (AIR_DENSITY, GRAVITY, drag_kg_per_m, drag_per_m, fly_in_time,
                                      fly_in_x, rolled_speed_squared)
from tests.support.flights import reference_flight

R = 0.11
#: drag deceleration constants (1/m) of the two balls in use: FIFA (Cd 0.25, 0.43 kg), rubber (Cd 0.47, 0.30 kg)
DRAGS = (drag_per_m(R, 0.43, 0.25), drag_per_m(R, 0.30, 0.47))


def launch_states(n, seed):
    """Airborne launches spread over what the backends produce (stand and rolling)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        pos = (rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(0.11, 0.3))
        vel = (rng.uniform(5.0, 20.0), rng.uniform(-6.0, 6.0), rng.uniform(1.0, 10.0))
        plane = rng.choice([3.0, 9.0])
        k = DRAGS[len(out) % 2]
        ref = reference_flight(pos, vel, plane, k, ground_z=R)
        if ref is not None:
            out.append((pos, vel, plane, k, ref))
    return out


def test_drag_constants_are_the_formula_and_each_other():
    assert drag_kg_per_m(R, 0.25) == pytest.approx(0.5 * 1.2 * 0.25 * math.pi * R * R, rel=1e-15)
    assert AIR_DENSITY == 1.2 and GRAVITY == 9.81
    assert drag_per_m(R, 0.43, 0.25) == drag_kg_per_m(R, 0.25) / 0.43
    # the analytic backend's earlier k = rho Cd pi r^2 / (2 m), bit for bit for the balls in use
    for m, cd in ((0.43, 0.25), (0.30, 0.25), (0.30, 0.47)):
        assert drag_per_m(R, m, cd) == 1.2 * cd * math.pi * R * R / (2.0 * m)


def test_both_integrators_match_an_independent_integrator():
    for pos, vel, plane, k, ((yr, zr), tr) in launch_states(30, seed=1):
        fx = fly_in_x(pos, vel, plane, k, R, steps=8)
        ft = fly_in_time(pos, vel, plane, k, R)
        assert not fx.landed and ft["event"] == "plane"
        assert abs(fx.y - yr) < 1e-4 and abs(fx.z - zr) < 1e-4 and abs(fx.t - tr) < 1e-5
        assert abs(ft["pos"][1] - yr) < 1e-4 and abs(ft["pos"][2] - zr) < 1e-4 and abs(ft["t"] - tr) < 1e-5


def test_the_two_integrators_agree_with_each_other():
    """Same ODE, different independent variable: the crossings agree far below a millimetre."""
    worst = 0.0
    for pos, vel, plane, k, _ in launch_states(60, seed=2):
        fx = fly_in_x(pos, vel, plane, k, R, steps=8)
        ft = fly_in_time(pos, vel, plane, k, R)
        worst = max(worst, abs(fx.y - ft["pos"][1]), abs(fx.z - ft["pos"][2]))
        assert fx.t == pytest.approx(ft["t"], abs=1e-5)
        assert fx.x == ft["pos"][0] == plane
    assert worst < 1e-4


def test_drag_free_flight_is_the_parabola_in_both():
    pos, vel, plane = (0.0, 0.1, 0.2), (10.0, -1.0, 4.0), 3.0
    t = 0.3
    want = (0.1 - 1.0 * t, 0.2 + 4.0 * t - 0.5 * GRAVITY * t * t)
    fx = fly_in_x(pos, vel, plane, 0.0, R, steps=3)
    ft = fly_in_time(pos, vel, plane, 0.0, R)
    assert (fx.y, fx.z, fx.t) == pytest.approx((*want, t), abs=1e-12)
    assert ft["pos"][1:] == pytest.approx(want, abs=1e-9) and ft["t"] == pytest.approx(t, abs=1e-9)
    assert fx.y_plane == fx.y and fx.slope == -0.1 and fx.speed == pytest.approx(math.hypot(10.0, 1.0))


def test_a_ball_that_comes_down_first_lands_in_both():
    pos, vel, plane, k = (0.0, 0.0, 0.2), (8.0, 1.0, 1.0), 9.0, DRAGS[1]
    fx = fly_in_x(pos, vel, plane, k, R, steps=8)
    ft = fly_in_time(pos, vel, plane, k, R)
    assert fx.landed and ft["event"] == "ground"
    assert fx.z == R and ft["pos"][2] == pytest.approx(R, abs=1e-9)
    # fly_in_x interpolates the landing linearly inside its 1.125 m step: within a tenth of it
    assert abs(fx.x - ft["pos"][0]) < 0.11 and abs(fx.t - ft["t"]) < 0.015
    assert fx.y == pytest.approx(fx.slope * fx.x) and fx.y_plane == pytest.approx(fx.slope * plane)
    # and with fine steps both find the same landing
    fine = fly_in_x(pos, vel, plane, k, R, steps=2000)
    assert abs(fine.x - ft["pos"][0]) < 1e-3 and abs(fine.t - ft["t"]) < 1e-4
    assert fine.speed == pytest.approx(math.hypot(*ft["vel"][:2]), abs=1e-3) and fine.speed < math.hypot(8.0, 1.0)


def test_a_ball_moving_away_never_flies_to_the_plane():
    assert fly_in_x((0, 0, 0.2), (-1.0, 0.0, 3.0), 3.0, 0.01, R, steps=8) is None
    assert fly_in_x((4.0, 0, 0.2), (5.0, 0.0, 3.0), 3.0, 0.01, R, steps=8) is None
    assert fly_in_time((0, 0, 0.2), (-1.0, 0.0, 3.0), 3.0, 0.01, R)["event"] == "away"


def test_rolled_speed_against_the_ode():
    a, k, v0 = 0.4, 0.02, 3.0
    sol = solve_ivp(lambda s, y: [(-a - k * y[0] ** 2) / y[0]], (0.0, 5.0), [v0], rtol=1e-11, atol=1e-12)
    assert rolled_speed_squared(v0, 5.0, a, k) == pytest.approx(sol.y[0, -1] ** 2, rel=1e-8)
    assert rolled_speed_squared(v0, 5.0, a, 0.0) == pytest.approx(v0 * v0 - 2 * a * 5.0)
    # far enough, it has stopped
    assert rolled_speed_squared(v0, 50.0, a, k) < 0.0
