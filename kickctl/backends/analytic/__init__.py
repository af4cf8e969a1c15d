"""A fast, physically motivated kick model: the analytic backend.

``AnalyticBackend`` executes a kick in closed form plus a short fixed-step
integration of the flight. It has the condition spaces of both tasks of
:mod:`kickctl.tasks` and is meant for the learning core's tests and for
research runs of hundreds of episodes; the PyBullet backend is the main world.

Frames are the tasks' frames: ``x`` toward the goal, ``z`` up, ``y`` left, the
kick spot at the origin of the ground plane.

Trajectory parameters ``h``
---------------------------
============  =====  ================  ============================================
task          unit   range             meaning
============  =====  ================  ============================================
rolling       s      [-0.02, 0.04]     ``timing``: foot's arrival at the kick spot
                                       minus the ball's (late > 0); ~0.011 centres
                                       the hit
both          m/s    [6, 16] / [3.5,7] ``swing_speed`` of the sweet spot
both          rad    [-0.8, 0.8] /     ``yaw``: swing direction from +x toward +y
                     [-0.5, 0.5]
both          rad    [-0.1, 0.6] /     ``loft``: swing direction's elevation
                     [-0.1, 0.7]
stand         m      [-0.1, 0.1]       ``impact_height`` of the sweet spot above the
                                       ball's centre (below lofts, beyond ~0.085
                                       misses)
============  =====  ================  ============================================

Rolling ``h = (timing, swing_speed, yaw, loft)``, nominal
``(0.011, 11, -0.095, 0.30)``; stand ``h = (impact_height, swing_speed, yaw,
loft)``, nominal ``(0, 5.5, 0, 0.33)``. Both nominals put the ball within a few
cm of the goal centre (rolling: at speed 2.5 m/s, angle 0). Over the whole
rolling condition space every corner of the goal is reachable; 75-100% of the h
box hits the ball (the timing window narrows as the ball gets faster). An x0
outside the task's declared ranges is refused (``ValueError``), as by every
backend (:mod:`kickctl.backends.contract`).

The model
---------
**Foot.** The foot's striking face is a spherical cap of radius ``R_f``
(curvature of the instep, 0.5 m: almost flat) and half-width ``w_f`` (0.07 m).
Near the ball the face's centre (the *sweet spot*) moves on a straight line at
the swing speed ``S`` along ``d = (cos(loft) cos(yaw), cos(loft) sin(yaw),
sin(loft))``; the face's normal at the sweet spot is ``d``. It passes the *aim
point* (the ball's centre at the kick spot, raised by the impact height
``zeta``) at time ``t_f``.

**Ball.** Rolling task: the ball rolls on the ground (centre at ``z = r``) in
direction ``(-sin(angle), cos(angle), 0)`` and passes the kick spot at
``t_b = 0`` with the x0 speed; the rolling deceleration (0.35 m/s^2) acts over
its approach (it is rolled in from further out; see ``record=True``) but is
neglected over the few milliseconds around contact. Stand task: the ball rests
on a stand with its centre at 0.16 m.

**Contact.** Sphere (ball, radius ``r``) against sphere (face, ``R_f``): the
first time ``t`` at which ``|c(t) - o(t)| = r + R_f`` (``c`` the ball's
centre, ``o`` the face sphere's centre) is the root of a quadratic, in closed
form. No root: "missed". The contact normal ``n`` (face centre -> ball centre)
tilts away from ``d`` when the ball is hit off the sweet spot; a contact point
further than ``w_f`` from the sweet spot is off the foot: "missed". In the
rolling task the foot's timing offset ``tau`` times the ball's speed sets the
off-centre distance, so a kick timed too far off misses (at 4 m/s the window is
about +-20 ms; at 1 m/s the whole ``tau`` range hits).

**Impact.** An instantaneous impulse with restitution ``e`` (0.75) along ``n``
between the ball (mass from the task) and the foot's effective mass
``M_f / (1 + (delta / rho_g)^2)`` (``M_f`` = 2.5 kg, radius of gyration
``rho_g`` = 0.06 m, ``delta`` the contact point's distance from the sweet spot:
an off-centre hit twists the foot and loses energy), plus a tangential grip
that removes a fraction ``beta`` (0.4: a thin shell, I = 2/3 m r^2, that sticks
to the foot loses 2/5 of it; spin is not modelled) of the relative tangential
velocity::

    v_launch = v_ball + (1 + e) mu ((u_foot - v_ball) . n) n - beta v_t,
    mu = M_eff / (M_eff + m_ball)

so the incoming ball's speed and direction change the launch velocity (what
stages 1 and 2 of the paper compensate for). A downward launch component is
absorbed by the ground (or the stand): ``vz`` is clipped at 0.

**Explicit cross-coupling** (scaled by the ``coupling`` option, 1 by default),
the paper's example: yawing the swing changes the time of impact (rolling:
``tau_eff = tau + coupling * 0.01 s/rad * yaw``) or the height of impact
(stand: ``zeta_eff = zeta + coupling * 0.02 m/rad * yaw``). The impact physics
couples the components anyway (the incoming velocity enters multiplied by the
foot's direction), so ``coupling = 0`` does not make the task separable.
The paper's four-stage decomposition therefore has a residual: with stages 1-2
solved exactly (every ball launched at :data:`DEMO_LAUNCH_VELOCITY`) and one
yaw and one loft correction per target shared by all incoming balls, the
goal-plane error over the goal mouth is about 0.16 m on average and 0.55 m at
worst (fast balls from +-45 degrees aimed at the posts); a yaw correction aimed
at y = 3 m misses by up to 0.36 m. Most of it is physical: a ball coming
toward the foot takes a larger impulse, so the same yaw turns it further.

**Flight.** Gravity and quadratic air drag (:mod:`kickctl.backends.physics`),
``a = -g e_z - k |v| v`` with ``k = rho Cd pi r^2 / (2 m)``
(:func:`~kickctl.backends.physics.drag_per_m`; ``Cd`` = 0.25 by default, radius
and mass from the task), no spin and no wind, integrated with the horizontal
distance ``x`` as the independent variable
(:func:`~kickctl.backends.physics.fly_in_x`): the lateral crossing is exact and
8 classical Runge-Kutta steps take the ball from the contact point to the goal
plane, so the crossing is at the last node (no interpolation). Against a
tolerance-1e-11 time-domain integration (``scipy.integrate.solve_ivp``) the
crossing agrees to a few micrometres (the tests assert 0.1 mm). Drag-free
(``drag_coefficient=0``) the integration is exact: the flight is a parabola,
which RK4 integrates exactly.

**Bounce.** None. A ball whose centre comes down to ``z = r`` before the goal
plane lands, keeps 70% of its horizontal speed and rolls on (rolling
deceleration plus drag, in closed form); it crosses the plane along the ground
at ``z = r`` if it still has speed there, else the trial is "no_crossing". A
ball launched with ``vx <= 0`` is "no_crossing" too. So the crossing height is
a continuous, non-decreasing function of loft with a plateau at ``z = r``.

**Noise** (``noise`` option, std in m, default 0): measurement noise, drawn only
from the ``rng`` passed to :meth:`AnalyticBackend.trial` (``None``: noise-free).
The reported crossing gets N(0, noise) on ``y`` and ``z``; the reported launch
velocity gets N(0, noise / distance * |v|) on each component (the same angular
error). With ``outlier_rate`` > 0 the reported crossing is, with that
probability, displaced by one ball diameter in a random direction (the paper's
motion-capture misidentifications). ``in_goal`` judges the reported crossing.
Infeasible trials report no noise and draw nothing from the rng.

Speed: ``python benchmarks/bench_gym.py`` times kicks per second through the backend and its
Gymnasium environment (docs/architecture.md, "Measurements", has the figures).
"""

from kickctl.backends.analytic.backend import DEMO_LAUNCH_VELOCITY, REACH, AnalyticBackend, KickConstants
from kickctl.backends.analytic.flight import FLIGHT_STEPS, fly_to_plane

__all__ = ["AnalyticBackend", "KickConstants", "fly_to_plane", "DEMO_LAUNCH_VELOCITY", "REACH", "FLIGHT_STEPS"]
