"""Working kicks of each task in the PyBullet scene: the demonstrations, as data.

The table is derived by ``python -m kickctl.backends.pybullet.calibrate``
(finite-difference Newton on the scene itself; see that module), which prints it
for pasting here when the scene changes; a test checks that it still does what
its notes say. The first entry of each task is the nominal kick of the
backend's ``h_space``.

* Stand task: kicks to the points :data:`STAND_POINTS` (the goal's centre first),
  solved for (yaw, speed) with loft and duration at their nominal values.
* Rolling task: balls rolled at angle 0 with the speeds :data:`ROLLING_SPEEDS`,
  all kicked along one launch velocity vector (the paper's stage 1): that of the
  kick that sends a 2.5 m/s ball to the centre of the goal mouth, solved for
  (yaw, loft, speed) with timing and duration at their nominal values.
* rolling-5d and rolling-6d: the rolling task's kicks (at the reference distance
  of 9 m and kick spot), then a 2.5 m/s ball at angle 0 kicked into the centre of
  the goal mouth at each end of the distance range and (rolling-6d) of the spot
  range (:meth:`Task.goal_demonstration_x0 <kickctl.tasks.Task.goal_demonstration_x0>`),
  solved for (yaw, speed) as the nominal is.
"""

from __future__ import annotations

__all__ = ["DEMONSTRATIONS", "STAND_POINTS", "ROLLING_SPEEDS"]

#: stand task: goal-plane points (y, z) in m the demonstrations aim at, the nominal's first
STAND_POINTS = ((0.0, 0.5), (-0.5, 0.3), (0.5, 0.3), (-0.5, 0.7), (0.5, 0.7))
#: rolling task: incoming speeds (m/s, at angle 0) of the demonstrations; the nominal's is 2.5
ROLLING_SPEEDS = (1.0, 1.75, 2.5, 3.25, 4.0)

#: task -> [(x0, h, note)]; the first entry of each task is its ``h_space.nominal``.
DEMONSTRATIONS: dict[str, list[tuple[tuple, tuple, str]]] = {
    "stand": [
        ((), (-0.00012, 0.55, 6.40675, 0.56), 'to (y, z) = (0.0, 0.5) m (nominal)'),
        ((), (-0.16526, 0.55, 5.79169, 0.56), 'to (y, z) = (-0.5, 0.3) m'),
        ((), (0.16503, 0.55, 5.79169, 0.56), 'to (y, z) = (0.5, 0.3) m'),
        ((), (-0.16526, 0.55, 7.35984, 0.56), 'to (y, z) = (-0.5, 0.7) m'),
        ((), (0.16503, 0.55, 7.35987, 0.56), 'to (y, z) = (0.5, 0.7) m'),
    ],
    "rolling": [
        ((2.5, 0.0), (0.0, -0.13355, 0.45, 12.05547, 0.62), '2.5 m/s at angle 0 into the middle of the goal (nominal)'),
        ((1.0, 0.0), (0.0, -0.05404, 0.46598, 12.33424, 0.62), '1.0 m/s at angle 0 along v = (14.72, 0.00, 5.08) m/s'),
        ((1.75, 0.0), (0.0, -0.09414, 0.45961, 12.22314, 0.62), '1.75 m/s at angle 0 along v = (14.72, 0.00, 5.08) m/s'),
        ((3.25, 0.0), (0.0, -0.17202, 0.43742, 11.83598, 0.62), '3.25 m/s at angle 0 along v = (14.72, 0.00, 5.08) m/s'),
        ((4.0, 0.0), (0.0, -0.20936, 0.42222, 11.57047, 0.62), '4.0 m/s at angle 0 along v = (14.72, 0.00, 5.08) m/s'),
    ],
    "rolling-5d": [
        ((2.5, 0.0, 9.0), (0.0, -0.13355, 0.45, 12.05547, 0.62), '2.5 m/s at angle 0 into the middle of the goal (nominal)'),
        ((1.0, 0.0, 9.0), (0.0, -0.05404, 0.46598, 12.33425, 0.62), '1.0 m/s at angle 0 along v = (14.72, 0.00, 5.08) m/s'),
        ((1.75, 0.0, 9.0), (0.0, -0.09415, 0.45961, 12.22314, 0.62), '1.75 m/s at angle 0 along v = (14.72, 0.00, 5.08) m/s'),
        ((3.25, 0.0, 9.0), (0.0, -0.17202, 0.43742, 11.83599, 0.62), '3.25 m/s at angle 0 along v = (14.72, 0.00, 5.08) m/s'),
        ((4.0, 0.0, 9.0), (0.0, -0.20937, 0.42222, 11.57048, 0.62), '4.0 m/s at angle 0 along v = (14.72, 0.00, 5.08) m/s'),
        ((2.5, 0.0, 6.0), (0.0, -0.14164, 0.45, 11.33929, 0.62), '2.5 m/s at angle 0, distance 6 m, into the middle of the goal'),
        ((2.5, 0.0, 12.0), (0.0, -0.12117, 0.45, 13.33141, 0.62), '2.5 m/s at angle 0, distance 12 m, into the middle of the goal'),
    ],
    "rolling-6d": [
        ((2.5, 0.0, 9.0, 0.0), (0.0, -0.13355, 0.45, 12.05547, 0.62), '2.5 m/s at angle 0 into the middle of the goal (nominal)'),
        ((1.0, 0.0, 9.0, 0.0), (0.0, -0.05404, 0.46598, 12.33425, 0.62), '1.0 m/s at angle 0 along v = (14.72, 0.00, 5.08) m/s'),
        ((1.75, 0.0, 9.0, 0.0), (0.0, -0.09415, 0.45961, 12.22314, 0.62), '1.75 m/s at angle 0 along v = (14.72, 0.00, 5.08) m/s'),
        ((3.25, 0.0, 9.0, 0.0), (0.0, -0.17202, 0.43742, 11.83599, 0.62), '3.25 m/s at angle 0 along v = (14.72, 0.00, 5.08) m/s'),
        ((4.0, 0.0, 9.0, 0.0), (0.0, -0.20937, 0.42222, 11.57048, 0.62), '4.0 m/s at angle 0 along v = (14.72, 0.00, 5.08) m/s'),
        ((2.5, 0.0, 6.0, 0.0), (0.0, -0.14164, 0.45, 11.33929, 0.62), '2.5 m/s at angle 0, distance 6 m, spot 0 m, into the middle of the goal'),
        ((2.5, 0.0, 12.0, 0.0), (0.0, -0.12117, 0.45, 13.33141, 0.62), '2.5 m/s at angle 0, distance 12 m, spot 0 m, into the middle of the goal'),
        ((2.5, 0.0, 9.0, -0.5), (0.0, -0.07635, 0.45, 12.30752, 0.62), '2.5 m/s at angle 0, distance 9 m, spot -0.5 m, into the middle of the goal'),
        ((2.5, 0.0, 9.0, 0.5), (0.0, -0.19017, 0.45, 11.82244, 0.62), '2.5 m/s at angle 0, distance 9 m, spot 0.5 m, into the middle of the goal'),
    ],
}
