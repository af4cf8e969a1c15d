"""HardwareBackend: trials on a real (or emulated) robot cell through a bridge.

``kickctl train ... --backend hardware --bridge tcp://HOST:PORT``. The
trajectory parameterisation ``h`` is the PyBullet stand backend's: a local,
GUI-less :class:`~kickctl.backends.pybullet.PyBulletBackend` serves only as the
*trajectory generator* (``h -> (t, q)``) and as forward kinematics for the
workspace check; every outcome comes from the cell. A trial:

1. generate the joint trajectory at the cell's controller rate, and prefix it
   with an approach move (minimum jerk, at most half of each limit, then a
   50 ms hold) from the pose the robot reports to the kick's first pose, since
   the kick's start pose depends on ``h``;
2. check it against the :class:`~kickctl.backends.hardware.envelope.SafetyEnvelope`
   (the cell's limits, its workspace box, continuity with the pose the robot
   reports); a failing trajectory is never sent and comes back as
   ``TrialOutcome(feasible=False, reason="refused", info={"refusal": ...})``;
3. wait until the cell is ready (the ball put back), send it with a fresh trial
   id, and wait for the result (re-sending the same id after a lost connection);
4. transform the raw tracker frames to the world frame and fit the flight
   (:func:`~kickctl.backends.hardware.mocap.fit_flight`); a flight that cannot be
   fitted is infeasible ``"tracking"``.

Only the stand task is supported: the rolling task needs a rig that rolls balls
at the robot, which the paper's cell (and this protocol) does not have.
"""

from __future__ import annotations

import logging
import uuid
from typing import Any, Callable

import numpy as np

from kickctl.backends import make_backend
from kickctl.backends.contract import (Backend, Demonstration, Feasibility, ForwardKinematics, ParameterSpace,
                                   TrajectoryGenerator, TrialOutcome)
from kickctl.backends.hardware.client import BridgeClient
from kickctl.backends.hardware.envelope import (
    DEFAULT_WORKSPACE, LBR4_LIMITS, EnvelopeCheck, SafetyEnvelope, Workspace, approach,
)
from kickctl.backends.hardware.mocap import fit_flight
from kickctl.backends.hardware.protocol import read_token
from kickctl.backends.limits import JointLimits
from kickctl.tasks import Task

__all__ = ["HardwareBackend"]

log = logging.getLogger("kickctl.hardware")


class HardwareBackend(Backend):
    """Trials executed by a robot cell behind a kickctl bridge.

    Parameters
    ----------
    task : Task
        Must be the stand task.
    bridge : str
        ``tcp://HOST:PORT`` of the bridge. A non-loopback host needs a token.
    token_file : str, optional
        File holding the shared token (mode 600). Otherwise ``$KICKCTL_BRIDGE_TOKEN``.
    timeout : float
        Seconds to wait for a reply (execution adds the trajectory's duration).
    give_up_after : float, optional
        Seconds without a connection after which a trial raises
        ``BridgeUnavailable``; default: wait indefinitely (the run pauses).
    backoff_max : float
        Largest wait (s) between reconnection attempts.
    drag : {"auto", "on", "off"}
        Drag in the flight fit (see :func:`~kickctl.backends.hardware.mocap.fit_flight`).
    inlier_threshold : float
        Outlier distance (m) of the flight fit.
    generator : TrajectoryGenerator, optional
        Maps ``h`` to joint trajectories (:class:`~kickctl.backends.contract.TrajectoryGenerator`);
        if it is also :class:`~kickctl.backends.contract.ForwardKinematics`, the envelope
        checks the foot's workspace. Default the registry's :attr:`DEFAULT_GENERATOR`
        backend for the task (the PyBullet stand scene, no GUI).
    on_status : callable, optional
        ``on_status(kind, message)`` for connection and ready-state lines (they
        also go to the ``kickctl.hardware`` logger).
    """

    name = "hardware"
    #: options of the other backends a hardware run tolerates (a regimen written for the simulator)
    ACCEPTED_OPTIONS = ("tracker_noise", "gui", "time_step", "dry_run")
    #: the backend (a name of :data:`kickctl.backends.BACKENDS`) that generates the trajectories
    #: when no ``generator`` is given
    DEFAULT_GENERATOR = "pybullet"

    def __init__(self, task: Task, *, bridge: str = "tcp://127.0.0.1:47300", token_file: str | None = None,
                 timeout: float = 10.0, give_up_after: float | None = None, backoff_max: float = 5.0,
                 drag: str = "auto", inlier_threshold: float = 0.03,
                 generator: TrajectoryGenerator | None = None,
                 on_status: Callable[[str, str], None] | None = None, **unused):
        if task.scene != "stand":
            raise ValueError(f"the hardware backend supports only the stand task, not {task.name!r}: "
                             "the rolling task needs a rig that rolls balls at the robot, which the "
                             "paper's cell does not have")
        super().__init__(task)
        for key in unused:
            if key not in self.ACCEPTED_OPTIONS:
                raise TypeError(f"HardwareBackend got an unexpected option {key!r}")
        if generator is not None and not isinstance(generator, TrajectoryGenerator):
            raise TypeError(f"generator {generator!r} is not a TrajectoryGenerator (h_space, "
                            "demonstrations, joint_trajectory, close)")
        self.bridge = bridge
        token = read_token(token_file)
        self.client = BridgeClient(bridge, token=token, timeout=timeout, give_up_after=give_up_after,
                                   backoff=(0.1, backoff_max), on_status=on_status)
        self.drag = drag
        self.inlier_threshold = float(inlier_threshold)
        if generator is None:   # asked of the registry by name: this backend knows no sibling's code
            generator = make_backend(self.DEFAULT_GENERATOR, task)
        self.generator = generator
        self._session = uuid.uuid4().hex[:12]
        self._counter = 0
        self._envelope: SafetyEnvelope | None = None
        self._envelope_cell: dict[str, Any] | None = None
        self._dry_note: str | None = None
        self.refused = 0

    # -- Backend interface ---------------------------------------------------
    @property
    def h_space(self) -> ParameterSpace:
        return self.generator.h_space

    def demonstrations(self) -> list[Demonstration]:
        return list(self.generator.demonstrations())

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d["bridge"] = self.bridge
        d["cell"] = _strip_cell(self.client.cell)
        if self._envelope is not None:
            d["envelope"] = self._envelope.describe()
        d["fit"] = {"drag": self.drag, "inlier_threshold": self.inlier_threshold}
        return d

    def close(self) -> None:
        if self.client.connected:
            try:
                self.client._call("bye", {}, timeout=1.0, stoppable=False)
            except Exception:
                pass
        self.client.close()
        self.generator.close()

    def preflight(self, timeout: float = 3.0) -> str | None:
        """One connection attempt (handshake, token, cell description) within about ``timeout`` s.

        Raises :class:`~kickctl.backends.hardware.client.BridgeAuthError` when the bridge
        wants a token that is missing or refuses the one given (waiting would not help);
        returns None when connected, else why no bridge answered (a run then waits for it).
        """
        saved = self.client.timeout, self.client.connect_timeout
        self.client.timeout = self.client.connect_timeout = min(float(timeout), saved[0])
        try:
            self.client.connect()
        except (OSError, ConnectionError, TimeoutError) as exc:
            return str(exc)
        finally:
            self.client.timeout, self.client.connect_timeout = saved
        return None

    # -- the envelope --------------------------------------------------------
    def envelope(self, *, connect: bool = True) -> SafetyEnvelope:
        """The safety envelope of the connected cell (connects if needed)."""
        if connect and self.client.cell is None:
            self.client.request("status")       # connects (waiting for the bridge if needed)
        if self._envelope is None or self._envelope_cell is not self.client.cell:
            # (re)built whenever the cell description changes, e.g. on reconnection
            self._envelope = self._envelope_for(self.client.cell)
            self._envelope_cell = self.client.cell
        return self._envelope

    def _envelope_for(self, cell: dict[str, Any] | None) -> SafetyEnvelope:
        if cell is None:
            limits, rate, ws = LBR4_LIMITS, 1000.0, DEFAULT_WORKSPACE
        else:
            limits = JointLimits.from_dict(cell["joints"], fallback=LBR4_LIMITS,
                                           source=cell["joints"].get("source", "cell"))
            rate = float(cell.get("controller_rate_hz", 1000.0))
            ws = Workspace.from_dict(cell["workspace"]) if cell.get("workspace") else DEFAULT_WORKSPACE
        fk = self.generator.foot_position if isinstance(self.generator, ForwardKinematics) else None
        return SafetyEnvelope(limits, rate, workspace=ws, foot_position=fk)

    def check_trajectory(self, x0, h) -> EnvelopeCheck:
        """Check what ``trial(x0, h)`` would send, without sending it (``--dry-run``).

        Connects for the handshake and the cell's limits and pose only; if no
        bridge answers, checks against the LBR4+ defaults and says so in
        ``notes``.
        """
        x0 = self.check_x0(x0)
        h = self.check_h(h)
        notes = []
        if self.client.cell is None and self._dry_note is None:
            try:
                self.client.connect()
            except (OSError, ConnectionError, TimeoutError) as exc:
                self._dry_note = (f"no bridge reachable at {self.bridge} ({exc}); checked against "
                                  f"{LBR4_LIMITS.source} at 1000 Hz and the default workspace, "
                                  "continuity with the robot's pose not checked")
                log.warning("%s", self._dry_note)
        if self.client.cell is not None:
            env = self.envelope(connect=False)
            try:
                current = self.client._call("status", {}).get("q")
            except (ConnectionError, TimeoutError) as exc:
                current = None
                notes.append(f"bridge lost during the dry run ({exc}); continuity not checked")
        else:
            env = self._envelope_for(None)
            current = None
            notes.append(self._dry_note)
        if not self.h_space.contains(h):
            return EnvelopeCheck(ok=False, reason="h lies outside the parameter space",
                                 violations=[{"kind": "h", "message": "h outside h_space"}],
                                 limits_source=env.limits.source, notes=notes)
        t, q = self.command(x0, h, env, current)
        res = env.check(t, q, current)
        res.notes = notes + res.notes
        return res

    def command(self, x0, h, env: SafetyEnvelope, current_q=None) -> tuple[np.ndarray, np.ndarray]:
        """The full trajectory sent for ``h``: an approach from ``current_q`` (if it is not
        already the kick's start pose), then the kick, at the cell's controller rate.
        ``x0`` is validated as by :meth:`trial`."""
        t, q = self.generator.joint_trajectory(self.check_x0(x0), h, rate_hz=env.rate_hz)
        t, q = np.asarray(t, float), np.asarray(q, float)
        if current_q is None:
            return t, q
        cur = np.asarray(current_q, float)
        if cur.shape == q[0].shape and np.max(np.abs(q[0] - cur)) > 1e-9:
            ta, qa = approach(cur, q[0], env.limits, env.rate_hz)
            q = np.vstack([qa, q[1:]])
            t = np.arange(len(q)) / env.rate_hz
        return t, q

    # -- trials ----------------------------------------------------------------
    def _checked(self, x0, h) -> tuple[np.ndarray, np.ndarray, EnvelopeCheck]:
        """The trajectory a trial of ``h`` would send now (approach from the pose the robot reports,
        then the kick) and the envelope's verdict on it: the one check both :meth:`feasibility` and
        a trial refuse by. Asks the cell for its status only; nothing moves."""
        env = self.envelope()
        current = self.client.status().get("q")
        t, q = self.command(x0, h, env, current)
        return t, q, env.check(t, q, current)

    def feasible_many(self, x0, H) -> np.ndarray:
        """:meth:`feasibility` of each row of ``H`` at ``x0``, asking the cell for its pose once for all of them
        (rows outside ``h_space`` are infeasible, as a trial of them would be)."""
        x0 = self.check_x0(x0)
        H = np.asarray(H, dtype=float).reshape(-1, self.h_space.dim)
        env = self.envelope()
        current = self.client.status().get("q")
        return np.array([self.h_space.contains(h) and env.check(*self.command(x0, h, env, current), current).ok
                         for h in H], dtype=bool)

    def _feasibility(self, x0, h) -> Feasibility:
        """The safety envelope's verdict on what the trial would send (:meth:`_checked`); nothing is sent.
        Infeasible with reason ``"refused"`` and ``info["refusal"]``, as the refused trial would be."""
        check = self._checked(x0, h)[2]
        if check.ok:
            return Feasibility(True)
        return Feasibility(False, "refused", {"refusal": check.to_dict()})

    def _trial(self, x0, h, rng, record) -> TrialOutcome:
        """Execute one kick on the cell.

        ``rng`` is ignored: a cell's noise is its own (the emulated cell seeds
        its tracker noise from its seed and the trial's trajectory).
        """
        t, q, check = self._checked(x0, h)
        if not check.ok:
            self.refused += 1
            log.warning("trajectory refused by the safety envelope, not sent: %s", check.reason)
            return TrialOutcome(feasible=False, reason="refused", info={"refusal": check.to_dict()})
        self._counter += 1
        trial_id = f"{self._session}-{self._counter:06d}"
        res = self.client.execute(trial_id, t, q, duration=float(t[-1] - t[0]))
        return self._outcome(trial_id, res, record)

    def _outcome(self, trial_id: str, res: dict[str, Any], record: bool) -> TrialOutcome:
        cell = self.client.cell or {}
        frame = (cell.get("tracker") or {}).get("frame") or {}
        R = np.asarray(frame.get("rotation", np.eye(3)), float)
        T = np.asarray(frame.get("translation", np.zeros(3)), float)
        tr = res["tracker"]
        ft = np.asarray(tr["t"], float)
        raw = np.array([[np.nan] * 3 if p is None else p for p in tr["pos"]], float).reshape(-1, 3)
        world = raw @ R.T + T
        goal = self.task.goal
        radius = float((cell.get("ball") or {}).get("radius", self.task.ball_radius))
        fit = fit_flight(ft, world, plane_x=goal.distance, ball_radius=radius, drag=self.drag,
                         inlier_threshold=self.inlier_threshold)
        robot = res.get("robot") or {}
        info: dict[str, Any] = {"trial_id": trial_id, "duplicate": bool(res.get("duplicate")),
                                "fit": fit.to_dict(), "robot_status": res.get("status")}
        if record:
            info.update(ball_t=ft, ball_pos=world, ball_inlier=fit.inliers,
                        joint_t=np.asarray(res["joints"]["t"], float),
                        joint_q=np.asarray(res["joints"]["q"], float))
        common = dict(peak_joint_speed=robot.get("peak_joint_speed"), info=info)
        if fit.feasible:
            y, z = fit.crossing
            return TrialOutcome(feasible=True, launch_velocity=fit.launch_velocity, crossing=fit.crossing,
                                contact=True, reached_plane=True, in_goal=goal.contains(y, z), **common)
        if fit.reason == "missed":
            return TrialOutcome(feasible=False, reason="missed", **common)
        lv = fit.launch_velocity if np.all(np.isfinite(fit.launch_velocity)) else np.full(3, np.nan)
        return TrialOutcome(feasible=False, reason=fit.reason, contact=True, launch_velocity=lv, **common)


def _strip_cell(cell):
    if cell is None:
        return None
    return {k: v for k, v in cell.items() if k != "faults"}
