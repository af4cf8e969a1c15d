"""An emulated robot cell that serves the bridge protocol over a real socket.

Behind the socket is a *world* that executes joint trajectories — by default
the PyBullet stand scene (:class:`PyBulletWorld`) — and a tracker model
(:class:`~kickctl.backends.tracking.TrackerModel`: frame rate, jitter,
dropped frames, marker misidentification) that turns the ball's true path into
the raw frames a motion-capture system would report, in the tracker's own frame.
Configurable faults (:class:`Faults`) exercise the client's error handling.

The cell records what it received (:attr:`EmulatedCell.received`, and a JSONL
journal when ``record`` is given). The journal also holds every executed
trial's stored reply, so a restarted cell with the same journal still answers
a retried trial id with the stored result instead of kicking again; and it
holds the true outcome (``truth``), which is never sent to the client.

Threads: one accept thread, one thread per connection, and one physics thread
that owns the world (a PyBullet client must not be shared between threads).
"""

from __future__ import annotations

import hmac
import json
import logging
import math
import os
import queue
import signal
import socket
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from kickctl.backends.hardware.envelope import DEFAULT_WORKSPACE, LBR4_LIMITS, Workspace
from kickctl.backends.hardware.protocol import (
    DEFAULT_PORT, MAX_MESSAGE, PROTOCOL_VERSION, BridgeError, LineReader, ProtocolError, auth_mac, encode,
    is_loopback, read_token, trajectory_digest,
)
from kickctl.backends.limits import JointLimits
from kickctl.backends.physics import GRAVITY
from kickctl.backends.tracking import TrackerModel, simulate_frames

__all__ = ["Faults", "World", "PyBulletWorld", "EmulatedCell", "serve_cli", "TRACKER_FRAME",
           "NOISY_TRACKER", "QUIET_TRACKER"]

log = logging.getLogger("kickctl.hardware.bridge")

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


# ---------------------------------------------------------------------------
# faults
# ---------------------------------------------------------------------------
@dataclass
class Faults:
    """Faults to inject, parsed from strings such as ``"drop-after=3"``.

    Attributes
    ----------
    drop_after : set of int
        After executing the N-th trial (1-based, counted over executions, not
        replays), close the connection without replying (once per N;
        ``drop-after=2,5`` drops twice).
    delay : float
        Seconds slept before every reply.
    estop_at : int or None
        The N-th execution engages the emergency stop halfway through the trajectory.
    slow_reset : float
        Seconds the cell spends putting the ball back after each trial.
    crash_after : int or None
        After executing the N-th trial, the whole bridge stops without replying
        (:func:`serve_cli` exits with code 1, a failure), as a crashed bridge process would.
    """

    drop_after: set[int] = field(default_factory=set)
    delay: float = 0.0
    estop_at: int | None = None
    slow_reset: float = 0.0
    crash_after: int | None = None

    @classmethod
    def parse(cls, items: list[str] | tuple[str, ...] | None) -> "Faults":
        f = cls()
        pieces: list[str] = []
        for raw in items or ():
            for piece in str(raw).split(","):
                piece = piece.strip()
                if not piece:
                    continue
                if "=" not in piece and pieces and pieces[-1].startswith("drop-after="):
                    piece = "drop-after=" + piece       # drop-after=2,4 means two drops
                pieces.append(piece)
        for item in pieces:
            key, sep, value = item.partition("=")
            if not sep:
                raise ValueError(f"fault {item!r}: expected NAME=VALUE")
            try:
                if key == "drop-after":
                    f.drop_after.add(_positive_int(value))
                elif key == "delay":
                    f.delay = _nonneg(value)
                elif key == "estop-at":
                    f.estop_at = _positive_int(value)
                elif key == "slow-reset":
                    f.slow_reset = _nonneg(value)
                elif key == "crash-after":
                    f.crash_after = _positive_int(value)
                else:
                    raise ValueError(f"unknown fault {key!r}; expected drop-after, delay, estop-at, "
                                     "slow-reset or crash-after")
            except ValueError as exc:
                raise ValueError(f"fault {item!r}: {exc}") from None
        return f

    def to_dict(self) -> dict[str, Any]:
        return {"drop_after": sorted(self.drop_after), "delay": self.delay, "estop_at": self.estop_at,
                "slow_reset": self.slow_reset, "crash_after": self.crash_after}


def _positive_int(v: str) -> int:
    n = int(v)
    if n < 1:
        raise ValueError("must be >= 1")
    return n


def _nonneg(v: str) -> float:
    x = float(v)
    if not (x >= 0 and math.isfinite(x)):
        raise ValueError("must be a finite number >= 0")
    return x


# ---------------------------------------------------------------------------
# worlds
# ---------------------------------------------------------------------------
class World:
    """What stands behind an emulated cell: a robot, a ball and a goal.

    Subclasses set the attributes and implement :meth:`execute`.
    """

    name = "world"
    limits: JointLimits = LBR4_LIMITS
    controller_rate_hz: float = 1000.0
    workspace: Workspace = DEFAULT_WORKSPACE
    goal: dict[str, float] = {"distance": 3.0, "width": 2.0, "height": 1.0}
    ball_radius: float = 0.11
    ball_rest: tuple[float, float, float] = (0.0, 0.0, 0.11)
    home_q: np.ndarray = np.zeros(7)

    def execute(self, t: np.ndarray, q: np.ndarray) -> dict[str, Any]:
        """Run a commanded trajectory; return ``ball_t``, ``ball_pos`` (true, world frame),
        ``joint_t``, ``joint_q`` (followed), and ``truth`` (a JSON-ready dict of the
        true outcome, for the record only)."""
        raise NotImplementedError

    def close(self) -> None:
        pass


class PyBulletWorld(World):
    """The PyBullet stand scene (:class:`kickctl.backends.pybullet.PyBulletBackend`).

    The cell reports the scene's own joint limits (position, velocity and torque,
    the backend's ``limits``); acceleration and jerk limits, which the URDF does not
    have, are those of ``acceleration`` and ``jerk`` (rad/s^2, rad/s^3; scalars or
    per joint), sized so that the scene's own kicks pass with a margin: over the
    corners of the stand scene's h box its strokes need at most 46 rad/s^2 and
    1320 rad/s^3 (joint 2), so the defaults are 80 and 3000. The robot's home
    pose is the nominal kick's start pose; after each trial the robot returns
    there while the ball is put back. The scene follows the ball only up to the
    goal plane; the emulated tracker sees it ``after_plane`` seconds longer
    (free motion from its last velocity), as a real tracker would.
    """

    name = "pybullet-stand"

    def __init__(self, *, acceleration: float | np.ndarray = 80.0, jerk: float | np.ndarray = 3000.0,
                 tracker_window: float = 1.5, after_plane: float = 0.15):
        from kickctl.backends import make_backend
        from kickctl.tasks import STAND

        self.backend = make_backend("pybullet", STAND)   # by name: the hardware package imports no sibling
        scene = self.backend.limits
        self.limits = replace(scene, acceleration=np.broadcast_to(np.asarray(acceleration, float), (scene.n,)),
                              jerk=np.broadcast_to(np.asarray(jerk, float), (scene.n,)),
                              source="emulated cell (PyBullet stand scene)")
        t, q = self.backend.joint_trajectory((), np.asarray(self.backend.h_space.nominal), rate_hz=1000.0)
        self.home_q = np.asarray(q[0], float).copy()
        self.goal = {"distance": STAND.goal.distance, "width": STAND.goal.width,
                     "height": STAND.goal.height}
        self.ball_radius = STAND.ball_radius
        self.tracker_window = tracker_window
        self.after_plane = after_plane
        self.workspace = DEFAULT_WORKSPACE

    def execute(self, t, q):
        out = self.backend.execute_joint_trajectory((), t, q, rng=None, record=True)
        info = out.info
        truth = {"feasible": out.feasible, "reason": out.reason,
                 "launch_velocity": _list(out.launch_velocity), "crossing": _list(out.crossing),
                 "contact": out.contact, "reached_plane": out.reached_plane}
        bt, bp = _continue_path(np.asarray(info["ball_t"], float), np.asarray(info["ball_pos"], float),
                                self.ball_radius, self.after_plane)
        return {"ball_t": bt, "ball_pos": bp,
                "joint_t": np.asarray(info["joint_t"], float), "joint_q": np.asarray(info["joint_q"], float),
                "truth": truth}

    def close(self):
        self.backend.close()


def _continue_path(bt: np.ndarray, bp: np.ndarray, radius: float, extra: float):
    """Extend a ball path that stops at the goal plane by ``extra`` seconds of free motion.

    The scene stops following the ball where it crosses the plane; a real
    tracker keeps seeing it (into the net). The continuation keeps the last
    sampled velocity, under gravity if the ball is in the air; a ball at rest
    stays put.
    """
    if extra <= 0 or len(bt) < 2:
        return bt, bp
    dt = float(bt[-1] - bt[-2])
    v = (bp[-1] - bp[-2]) / dt
    if not np.all(np.isfinite(v)) or np.linalg.norm(v) < 1e-6 or dt <= 0:
        return bt, bp
    airborne = bp[-1, 2] > radius + 1e-3 or v[2] > 1e-3
    tau = np.arange(1, int(math.ceil(extra / dt)) + 1) * dt
    ext = bp[-1] + np.outer(tau, v)
    if airborne:
        ext[:, 2] -= 0.5 * GRAVITY * tau**2
        ext[:, 2] = np.maximum(ext[:, 2], radius)
    return np.concatenate([bt, bt[-1] + tau]), np.vstack([bp, ext])


def _list(a):
    return [None if not math.isfinite(float(v)) else float(v) for v in np.asarray(a, float).ravel()]


# ---------------------------------------------------------------------------
# the cell
# ---------------------------------------------------------------------------
class _Drop(Exception):
    """Close this connection without replying (fault injection)."""


class _Crash(Exception):
    """Stop the whole bridge without replying (fault injection)."""


class EmulatedCell:
    """A bridge serving the protocol for an emulated cell.

    Parameters
    ----------
    world_factory : callable
        Builds the :class:`World`; called once, in the physics thread.
    host, port : str, int
        Address to listen on (port 0 picks a free one; see :attr:`address`).
    token : str, optional
        Shared secret clients must prove (HMAC of a nonce). Required for a
        non-loopback ``host``: without it, construction raises ``PermissionError``.
    tracker : TrackerModel
        The tracker model applied to the ball's true path.
    faults : Faults
    record : path, optional
        JSONL journal: every request received, every result; reloaded at start
        so a restarted cell keeps its stored results. It must be writable
        (``OSError`` at construction otherwise).
    seed : int
        Root of the tracker noise; a trial's noise depends only on ``seed``, its
        trajectory and how many times that trajectory ran before on this cell.
    reset_time : float
        Seconds to put the ball back after a trial (``slow-reset`` fault overrides).
    max_message : int
        Longest request line (bytes) accepted; a longer one gets ``bad_request`` and the
        connection is closed (default the protocol's 64 MiB).
    """

    def __init__(self, world_factory: Callable[[], World], *, host: str = "127.0.0.1", port: int = 0,
                 token: str | None = None, tracker: TrackerModel = NOISY_TRACKER,
                 faults: Faults | None = None, record: str | os.PathLike | None = None,
                 seed: int = 0, reset_time: float = 0.0, max_message: int = MAX_MESSAGE):
        if not is_loopback(host) and not token:
            raise PermissionError(f"refusing to listen on non-loopback address {host!r} without a token "
                                  f"(give a token file or set KICKCTL_BRIDGE_TOKEN)")
        self.host, self.token, self.tracker = host, token, tracker
        self.max_message = int(max_message)
        self.faults = faults or Faults()
        self.seed = int(seed)
        self.reset_time = self.faults.slow_reset if self.faults.slow_reset else float(reset_time)
        self.record_path = Path(record) if record is not None else None
        if self.record_path is not None:
            try:                # fail now, not in a request thread, if it cannot be written
                with open(self.record_path, "a", encoding="utf-8"):
                    pass
            except OSError as exc:
                raise OSError(f"cannot write the journal {self.record_path}: {exc.strerror}") from None
        self.received: list[dict[str, Any]] = []
        self.executions = 0
        self.state = "starting"
        self._results: dict[str, tuple[str, dict[str, Any]]] = {}
        self._digest_count: dict[str, int] = {}
        self._inflight: dict[str, threading.Event] = {}
        self._dropped: set[int] = set()
        self._ready_at = 0.0
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._crashed = threading.Event()
        self._jobs: queue.Queue = queue.Queue()
        self._conns: set[socket.socket] = set()
        self.session = uuid.uuid4().hex[:8]
        self._load_journal()
        # physics thread (owns the world)
        self._world_ready = threading.Event()
        self._world_error: BaseException | None = None
        self._physics = threading.Thread(target=self._physics_loop, args=(world_factory,),
                                         name="cell-physics", daemon=True)
        self._physics.start()
        self._world_ready.wait()
        if self._world_error is not None:
            raise self._world_error
        try:
            self._sock = socket.create_server((host, port), reuse_port=False)
        except OSError as exc:
            self._jobs.put(None)            # the physics thread closes the world and ends
            raise OSError(f"cannot listen on {host}:{port}: {exc.strerror}") from None
        self._sock.settimeout(0.1)
        self.address = f"tcp://{host}:{self._sock.getsockname()[1]}"
        self.port = self._sock.getsockname()[1]
        self.state = "ready"
        self._acceptor: threading.Thread | None = None

    # -- lifecycle ---------------------------------------------------------
    def start(self) -> "EmulatedCell":
        """Serve in background threads; returns self."""
        self._acceptor = threading.Thread(target=self._accept_loop, name="cell-accept", daemon=True)
        self._acceptor.start()
        return self

    def serve_forever(self) -> int:
        """Serve in this thread until :meth:`stop` or a crash fault; returns an exit code:
        0 after :meth:`stop`, 1 after a crash (a failure)."""
        self._accept_loop()
        return 1 if self._crashed.is_set() else 0

    def stop(self) -> None:
        """Stop serving, close every connection and the world."""
        self._stop.set()
        with self._lock:
            conns = list(self._conns)
        for c in conns:
            _close(c)
        if self._acceptor is not None and self._acceptor is not threading.current_thread():
            self._acceptor.join(timeout=5)
        _close(self._sock)
        self._jobs.put(None)
        self._physics.join(timeout=5)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
        return False

    # -- journal -----------------------------------------------------------
    def _load_journal(self) -> None:
        if self.record_path is None or not self.record_path.exists():
            return
        with open(self.record_path, encoding="utf-8") as fh:
            for line in fh:
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:
                    continue          # a truncated last line
                if rec.get("event") == "result":
                    self._results[rec["trial_id"]] = (rec["digest"], rec["reply"])
                    self._digest_count[rec["digest"]] = self._digest_count.get(rec["digest"], 0) + 1
                    self.executions = max(self.executions, int(rec.get("execution", 0)))

    def _journal(self, rec: dict[str, Any]) -> None:
        if self.record_path is None:
            return
        with open(self.record_path, "a", encoding="utf-8") as fh:
            fh.write(encode(rec).decode("utf-8"))
            fh.flush()
            os.fsync(fh.fileno())

    def _note(self, rec: dict[str, Any]) -> None:
        with self._lock:
            self.received.append(rec)
        self._journal({"event": "received", **rec})

    # -- threads -----------------------------------------------------------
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

    def _accept_loop(self):
        while not self._stop.is_set():
            try:
                conn, _ = self._sock.accept()
            except socket.timeout:
                continue
            except OSError:
                break
            with self._lock:
                self._conns.add(conn)
            threading.Thread(target=self._serve_conn, args=(conn,), name="cell-conn", daemon=True).start()

    def _serve_conn(self, conn: socket.socket):
        conn.settimeout(0.2)
        reader = LineReader(conn, self.max_message)
        authed = self.token is None
        greeted = False
        nonce = uuid.uuid4().hex
        try:
            while not self._stop.is_set():
                try:
                    msg = reader.read()
                except socket.timeout:
                    continue
                except ProtocolError as exc:    # garbage, too deep, too long: say so, never a traceback
                    self._note({"type": None, "action": "bad_request", "reason": str(exc)})
                    conn.sendall(encode({"seq": None, "ok": False,
                                         "error": {"code": "bad_request", "message": str(exc)}}))
                    if exc.resync:
                        continue
                    break                       # the rest of an over-long line cannot be trusted
                seq = msg.get("seq")
                kind = msg.get("type")
                try:
                    if isinstance(seq, bool) or not isinstance(seq, int):
                        seq = None
                        raise BridgeError("bad_request", "seq must be an integer")
                    if not isinstance(kind, str):
                        raise BridgeError("bad_request", "type must be a string")
                    if kind == "hello":
                        reply = self._hello(msg, nonce)
                        greeted = True
                    elif not greeted:
                        raise BridgeError("bad_request", "say hello first")
                    elif kind == "auth":
                        if self.token is None or hmac.compare_digest(
                                str(msg.get("mac", "")), auth_mac(self.token, nonce)):
                            authed = True
                            reply = {"authenticated": True}
                        else:
                            raise BridgeError("unauthorized", "wrong token")
                    elif not authed:
                        raise BridgeError("unauthorized", "authenticate first (auth with HMAC of the nonce)")
                    else:
                        reply = self._dispatch(kind, msg)
                    out = {"seq": seq, "ok": True, **reply}
                except BridgeError as exc:
                    out = {"seq": seq, "ok": False, "error": {"code": exc.code, "message": exc.message}}
                if kind not in _SELF_NOTED or not out["ok"] and out["error"]["code"] in ("bad_request", "unauthorized"):
                    # every request received goes to the journal (execute and the stops note their own)
                    self._note({"type": kind if isinstance(kind, str) else None, "seq": seq,
                                "action": "ok" if out["ok"] else out["error"]["code"]})
                if self.faults.delay:
                    time.sleep(self.faults.delay)
                conn.sendall(encode(out))
                if msg.get("type") == "bye":
                    break
        except _Drop:
            log.warning("fault: dropping the connection")
        except _Crash:
            log.warning("fault: bridge crash")
            self._crashed.set()
            self._stop.set()
            _close(self._sock)
        except (ConnectionError, OSError):
            pass
        finally:
            with self._lock:
                self._conns.discard(conn)
            _close(conn)

    # -- requests ----------------------------------------------------------
    def _hello(self, msg, nonce):
        if msg.get("protocol") != PROTOCOL_VERSION:
            raise BridgeError("version", f"bridge speaks protocol {PROTOCOL_VERSION}, "
                                         f"client sent {msg.get('protocol')!r}")
        return {"protocol": PROTOCOL_VERSION, "bridge": "kickctl emulated cell", "session": self.session,
                "auth_required": self.token is not None, "nonce": nonce}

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

    def _status(self) -> dict[str, Any]:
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

    def _dispatch(self, kind, msg):
        if kind == "describe":
            return {"cell": self.describe()}
        if kind == "status":
            return self._status()
        if kind == "execute":
            return self._execute(msg)
        if kind == "result":
            tid = str(msg.get("trial_id", ""))
            with self._lock:
                stored = self._results.get(tid)
            if stored is None:
                return {"trial_id": tid, "known": False}
            return {"known": True, **stored[1]}
        if kind == "abort":
            self._note({"type": "abort", "trial_id": msg.get("trial_id")})
            return {"aborted": False, "message": "no trial in progress (emulated trials are instantaneous)"}
        if kind == "estop":
            with self._lock:
                self.state = "estopped"
            self._note({"type": "estop"})
            return {"state": "estopped"}
        if kind == "clear_estop":
            with self._lock:
                if self.state == "estopped":
                    self.state = "ready"
            self._note({"type": "clear_estop"})
            return {"state": self.state}
        if kind == "bye":
            return {}
        raise BridgeError("unknown_type", f"unknown request type {kind!r}")

    def _execute(self, msg):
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
                        self._note({"type": "execute", "trial_id": tid, "digest": digest, "action": "conflict"})
                        raise BridgeError("conflict", f"trial id {tid} was already used for another trajectory")
                    self._note({"type": "execute", "trial_id": tid, "digest": digest, "action": "replayed"})
                    reply = dict(stored[1])
                    reply["duplicate"] = True
                    if reply.get("status") == "estopped":
                        raise BridgeError("estopped", "the emergency stop was engaged during this trial")
                    return reply
                ev = self._inflight.get(tid)
                if ev is None:
                    status = self._status()["state"]
                    if status == "estopped":
                        self._note({"type": "execute", "trial_id": tid, "digest": digest, "action": "estopped"})
                        raise BridgeError("estopped", "the emergency stop is engaged")
                    if status == "resetting":
                        self._note({"type": "execute", "trial_id": tid, "digest": digest, "action": "not_ready"})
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
                self._note({"type": "execute", "trial_id": tid, "digest": digest, "action": "refused",
                            "reason": problem})
                raise BridgeError("refused", problem)
            with self._lock:
                self.executions += 1
                n_exec = self.executions
            estop = self.faults.estop_at == n_exec
            if estop:
                half = max(2, len(t) // 2)
                t_run, q_run = t[:half], q[:half]
            else:
                t_run, q_run = t, q
            res = self._run_physics(lambda w: w.execute(t_run, q_run))
            with self._lock:
                nth = self._digest_count[digest] = self._digest_count.get(digest, 0) + 1
            reply = self._make_reply(tid, n_exec, res, estop, digest, nth)
            self._note({"type": "execute", "trial_id": tid, "digest": digest, "action": "executed",
                        "execution": n_exec, "samples": int(len(t))})
            with self._lock:
                self._results[tid] = (digest, reply)
                if estop:
                    self.state = "estopped"
                else:
                    self.state = "resetting" if self.reset_time > 0 else "ready"
                    self._ready_at = time.monotonic() + self.reset_time
            self._journal({"event": "result", "trial_id": tid, "digest": digest, "execution": n_exec,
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
        if self.faults.crash_after == n_exec:
            raise _Crash()
        if n_exec in self.faults.drop_after and n_exec not in self._dropped:
            self._dropped.add(n_exec)
            raise _Drop()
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


#: request types that write their own, richer journal entry when handled
_SELF_NOTED = ("execute", "abort", "estop", "clear_estop")


def _close(s):
    try:
        s.close()
    except OSError:
        pass


# ---------------------------------------------------------------------------
# command line entry (kickctl bridge)
# ---------------------------------------------------------------------------
def serve_cli(emulate: bool, host: str = "127.0.0.1", port: int = DEFAULT_PORT,
              faults: list[str] | None = None, token_file: str | None = None,
              record: str | None = None, tracker_noise: bool = True, *, seed: int = 0) -> int:
    """Run ``kickctl bridge``: serve the emulated cell until interrupted.

    Returns one of kickctl's exit codes: 0 when stopped, 1 after the cell
    crashed (a ``crash-after`` fault), 2 for bad usage or input (no
    ``--emulate``, a port outside 0-65535, a non-loopback address without a
    token, a bad token file, fault string or journal path, an address in use;
    one line on stderr), 130 after Ctrl-C or SIGTERM.
    """
    if not emulate:
        print("kickctl bridge: only the emulated cell ships with kickctl (use --emulate); a real cell "
              "runs its own bridge speaking docs/hardware-protocol.md", file=sys.stderr)
        return 2
    if not 0 <= port <= 65535:
        print(f"kickctl bridge: --port must be between 0 and 65535 (got {port})", file=sys.stderr)
        return 2
    try:
        fl = Faults.parse(faults)
        token = read_token(token_file)
        cell = EmulatedCell(PyBulletWorld, host=host, port=port, token=token,
                            tracker=NOISY_TRACKER if tracker_noise else QUIET_TRACKER,
                            faults=fl, record=record, seed=seed)
    except (ValueError, PermissionError, OSError) as exc:
        print(f"kickctl bridge: {exc}", file=sys.stderr)
        return 2
    print(f"kickctl bridge: emulated stand cell listening on {cell.address} "
          f"(tracker noise {'on' if tracker_noise else 'off'}; faults {fl.to_dict()}"
          f"{'; token required' if token else ''})", file=sys.stderr, flush=True)
    def on_term(signum, frame):
        raise KeyboardInterrupt     # SIGTERM (systemd, schedulers) stops the bridge as Ctrl-C does

    old = signal.signal(signal.SIGTERM, on_term) if threading.current_thread() is threading.main_thread() else None
    try:
        return cell.serve_forever()
    except KeyboardInterrupt:
        return 130
    finally:
        cell.stop()
        if old is not None:
            signal.signal(signal.SIGTERM, old)
