"""The emulated cell itself, behind the socket: its state machine, its trials and its tracker.

:class:`Cell` answers the protocol's requests once a connection has greeted and authenticated
(:mod:`~kickctl.backends.hardware.server` does that): it describes itself, reports its state
(``ready``, ``busy``, ``resetting``, ``estopped``), executes a trajectory once per trial id (a retried
id gets the stored result; the same id on two connections at once runs once), and turns the ball's
true path into the raw frames a motion-capture system would report, in the tracker's own frame
(:class:`~kickctl.backends.tracking.TrackerModel`: frame rate, jitter, dropped frames, marker
misidentification). A physics thread owns the world (a PyBullet client must not be shared between
threads).
"""

from __future__ import annotations

import queue
import threading
import time
from typing import Any, Callable

import numpy as np

from kickctl.backends.hardware.faults import Faults
from kickctl.backends.hardware.journal import Journal
from kickctl.backends.hardware.protocol import BridgeError, trajectory_digest
from kickctl.backends.hardware.world import World
from kickctl.backends.tracking import TrackerModel, simulate_frames

__all__ = ["Cell", "TRACKER_FRAME", "NOISY_TRACKER", "QUIET_TRACKER", "SELF_NOTED"]

#: Tracker-to-world transform of the emulated OptiTrack (y up, as Motive reports by
#: default): world x = tracker z, world y = tracker x, world z = tracker y, and the
#: tracker's origin is 1.5 m toward the goal and 2 m to the robot's right.
TRACKER_FRAME = {
    "name": "optitrack",
    "up": "y",
    "rotation": [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
    "translation": [1.5, -2.0, 0.0],
}

#: the tracker of the paper's cell: jitter, drops and misidentifications
NOISY_TRACKER = TrackerModel()
#: same frame rate, exact positions (no noise)
QUIET_TRACKER = TrackerModel(jitter=0.0, dropout=0.0, misid=0.0)

#: request types that write their own, richer journal entry when handled
SELF_NOTED = ("execute", "abort", "estop", "clear_estop")


class Cell:
    """The cell's state and trials (see the module's docstring); the parameters are
    :class:`~kickctl.backends.hardware.server.EmulatedCell`'s.

    Its state is ``starting`` until the server listens (and sets ``ready``). Raises what the world
    factory raised, in the constructor.
    """

    def __init__(self, world_factory: Callable[[], World], *, tracker: TrackerModel, faults: Faults,
                 journal: Journal, seed: int, reset_time: float):
        self.tracker, self.faults, self.journal, self.seed = tracker, faults, journal, int(seed)
        self.reset_time = self.faults.slow_reset if self.faults.slow_reset else float(reset_time)
        self.received: list[dict[str, Any]] = []
        self.state = "starting"
        stored = journal.load()
        self.executions = stored.executions
        self._results = stored.results
        self._digest_count = stored.digest_count
        self._inflight: dict[str, threading.Event] = {}
        self._dropped: set[int] = set()
        self._ready_at = 0.0
        self._lock = threading.RLock()
        self._jobs: queue.Queue = queue.Queue()
        # physics thread (owns the world)
        self._world_ready = threading.Event()
        self._world_error: BaseException | None = None
        self._physics = threading.Thread(target=self._physics_loop, args=(world_factory,),
                                         name="cell-physics", daemon=True)
        self._physics.start()
        self._world_ready.wait()
        if self._world_error is not None:
            raise self._world_error

    def close(self) -> None:
        """End the physics thread, which closes the world."""
        self._jobs.put(None)
        self._physics.join(timeout=5)

    def note(self, rec: dict[str, Any]) -> None:
        """Record a request received (:attr:`received` and the journal)."""
        with self._lock:
            self.received.append(rec)
        self.journal.write({"event": "received", **rec})

    # -- the physics thread ------------------------------------------------
    def _physics_loop(self, factory):
        try:
            self.world = factory()
        except BaseException as exc:      # reported to the constructor
            self._world_error = exc
            self._world_ready.set()
            return
        self._world_ready.set()
        while True:
            job = self._jobs.get()
            if job is None:
                break
            fn, box, done = job
            try:
                box["value"] = fn(self.world)
            except BaseException as exc:
                box["error"] = exc
            done.set()
        self.world.close()

    def _run_physics(self, fn):
        box, done = {}, threading.Event()
        self._jobs.put((fn, box, done))
        done.wait()
        if "error" in box:
            raise box["error"]
        return box["value"]

    # -- requests ----------------------------------------------------------
    def describe(self) -> dict[str, Any]:
        w = self.world
        return {
            "name": f"emulated stand cell ({w.name})",
            "robot": "emulated KUKA arm with kicking foot",
            "joints": w.limits.to_dict(),
            "controller_rate_hz": w.controller_rate_hz,
            "home_q": np.asarray(w.home_q, float).tolist(),
            "workspace": w.workspace.to_dict(),
            "goal": dict(w.goal),
            "ball": {"radius": w.ball_radius},
            "tracker": {"model": "emulated OptiTrack V120:Trio", "rate_hz": self.tracker.rate_hz,
                        "frame": TRACKER_FRAME, "noise": self.tracker.to_dict()},
            "result_window": getattr(w, "tracker_window", 1.5),
            "faults": self.faults.to_dict(),
        }

    def status(self) -> dict[str, Any]:
        with self._lock:
            state = self.state
            if state == "resetting" and time.monotonic() >= self._ready_at:
                self.state = state = "ready"
            wait = max(0.0, self._ready_at - time.monotonic()) if state == "resetting" else 0.0
            return {"state": state, "q": np.asarray(self.world.home_q, float).tolist(),
                    "executions": self.executions, "reset_remaining": wait,
                    "message": {"ready": "ready for a trial",
                                "resetting": "waiting for the ball to be put back",
                                "estopped": "emergency stop engaged",
                                "busy": "executing a trial"}.get(state, state)}

    def dispatch(self, kind, msg):
        """The reply to a request of type ``kind`` (after hello and auth); raises BridgeError, or
        :class:`~kickctl.backends.hardware.faults.Drop` / ``Crash`` for an injected fault."""
        if kind == "describe":
            return {"cell": self.describe()}
        if kind == "status":
            return self.status()
        if kind == "execute":
            return self.execute(msg)
        if kind == "result":
            tid = str(msg.get("trial_id", ""))
            with self._lock:
                stored = self._results.get(tid)
            if stored is None:
                return {"trial_id": tid, "known": False}
            return {"known": True, **stored[1]}
        if kind == "abort":
            self.note({"type": "abort", "trial_id": msg.get("trial_id")})
            return {"aborted": False, "message": "no trial in progress (emulated trials are instantaneous)"}
        if kind == "estop":
            with self._lock:
                self.state = "estopped"
            self.note({"type": "estop"})
            return {"state": "estopped"}
        if kind == "clear_estop":
            with self._lock:
                if self.state == "estopped":
                    self.state = "ready"
            self.note({"type": "clear_estop"})
            return {"state": self.state}
        if kind == "bye":
            return {}
        raise BridgeError("unknown_type", f"unknown request type {kind!r}")

    def execute(self, msg):
        tid = msg.get("trial_id")
        if not isinstance(tid, str) or not tid:
            raise BridgeError("bad_request", "execute needs a trial_id string")
        try:
            t = np.asarray(msg["t"], float)
            q = np.asarray(msg["q"], float)
        except (KeyError, TypeError, ValueError):
            raise BridgeError("bad_request", "execute needs numeric t and q") from None
        digest = trajectory_digest(t, q)
        while True:
            with self._lock:
                stored = self._results.get(tid)
                if stored is not None:
                    if stored[0] != digest:
                        self.note({"type": "execute", "trial_id": tid, "digest": digest, "action": "conflict"})
                        raise BridgeError("conflict", f"trial id {tid} was already used for another trajectory")
                    self.note({"type": "execute", "trial_id": tid, "digest": digest, "action": "replayed"})
                    reply = dict(stored[1])
                    reply["duplicate"] = True
                    if reply.get("status") == "estopped":
                        raise BridgeError("estopped", "the emergency stop was engaged during this trial")
                    return reply
                ev = self._inflight.get(tid)
                if ev is None:
                    status = self.status()["state"]
                    if status == "estopped":
                        self.note({"type": "execute", "trial_id": tid, "digest": digest, "action": "estopped"})
                        raise BridgeError("estopped", "the emergency stop is engaged")
                    if status == "resetting":
                        self.note({"type": "execute", "trial_id": tid, "digest": digest, "action": "not_ready"})
                        raise BridgeError("not_ready", "waiting for the ball to be put back")
                    if status == "busy":
                        raise BridgeError("not_ready", "another trial is executing")
                    ev = self._inflight[tid] = threading.Event()
                    self.state = "busy"
                    break
            ev.wait()     # the same id is executing on another connection: wait, then replay

        try:
            problem = self._own_check(t, q)
            if problem:
                with self._lock:
                    self.state = "ready"
                self.note({"type": "execute", "trial_id": tid, "digest": digest, "action": "refused",
                           "reason": problem})
                raise BridgeError("refused", problem)
            with self._lock:
                self.executions += 1
                n_exec = self.executions
            estop = self.faults.cut(n_exec)
            if estop:
                half = max(2, len(t) // 2)
                t_run, q_run = t[:half], q[:half]
            else:
                t_run, q_run = t, q
            res = self._run_physics(lambda w: w.execute(t_run, q_run))
            with self._lock:
                nth = self._digest_count[digest] = self._digest_count.get(digest, 0) + 1
            reply = self._make_reply(tid, n_exec, res, estop, digest, nth)
            self.note({"type": "execute", "trial_id": tid, "digest": digest, "action": "executed",
                       "execution": n_exec, "samples": int(len(t))})
            with self._lock:
                self._results[tid] = (digest, reply)
                if estop:
                    self.state = "estopped"
                else:
                    self.state = "resetting" if self.reset_time > 0 else "ready"
                    self._ready_at = time.monotonic() + self.reset_time
            self.journal.write({"event": "result", "trial_id": tid, "digest": digest, "execution": n_exec,
                                "reply": reply, "truth": res.get("truth")})
        finally:
            with self._lock:
                ev = self._inflight.pop(tid, None)
                if self.state == "busy":
                    self.state = "ready"
            if ev is not None:
                ev.set()
        if estop:
            raise BridgeError("estopped", "the emergency stop was engaged during this trial")
        self.faults.after(n_exec, self._dropped)
        return dict(reply, duplicate=False)

    def _own_check(self, t, q) -> str | None:
        """The bridge's own last line of defence: shapes, positions, velocities (5 % slack)."""
        lim = self.world.limits
        if q.ndim != 2 or q.shape[1] != lim.n or len(t) != len(q) or len(t) < 2:
            return f"q must have shape (len(t), {lim.n})"
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(t))):
            return "non-finite values"
        if np.any(q < lim.lower - 1e-6) or np.any(q > lim.upper + 1e-6):
            return "joint position limit"
        v = np.abs(np.diff(q, axis=0)) / np.maximum(np.diff(t), 1e-9)[:, None]
        if np.any(v > 1.05 * lim.velocity):
            return "joint velocity limit"
        return None

    def _make_reply(self, tid, n_exec, res, estop, digest, nth) -> dict[str, Any]:
        # tracker noise from (seed, trajectory, how often this trajectory ran): a fresh cell
        # with the same seed reproduces a run's frames whatever the client's trial ids
        rng = np.random.default_rng([self.seed, int(digest[:16], 16), nth])
        quiet = self.tracker.jitter == 0 and self.tracker.dropout == 0 and self.tracker.misid == 0
        ft, fp, _ = simulate_frames(res["ball_t"], res["ball_pos"], self.tracker, None if quiet else rng)
        R = np.asarray(TRACKER_FRAME["rotation"])
        T = np.asarray(TRACKER_FRAME["translation"])
        fp_tr = (fp - T) @ R          # world -> tracker: R^T (p - T), row-wise
        jq = np.asarray(res["joint_q"], float)
        jt = np.asarray(res["joint_t"], float)
        peak = (np.max(np.abs(np.diff(jq, axis=0)) / np.diff(jt)[:, None], axis=0).tolist()
                if len(jt) > 1 else [0.0] * jq.shape[1])
        return {
            "trial_id": tid, "execution": n_exec,
            "status": "estopped" if estop else "completed",
            "tracker": {"t": ft.tolist(), "pos": [None if not np.all(np.isfinite(r)) else r.tolist()
                                                   for r in fp_tr], "frame": TRACKER_FRAME["name"]},
            "joints": {"t": jt.tolist(), "q": jq.tolist()},
            "robot": {"peak_joint_speed": peak, "q_end": jq[-1].tolist() if len(jq) else None,
                      "estop": bool(estop)},
        }
