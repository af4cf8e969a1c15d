"""The emulated cell's server: :class:`EmulatedCell` listens on a real socket and speaks the bridge
protocol (hello, HMAC auth, one reply per request) for a :class:`~kickctl.backends.hardware.cell.Cell`.

Threads: one accept thread, one thread per connection, and the cell's physics thread.
"""

from __future__ import annotations

import hmac
import logging
import os
import socket
import threading
import time
import uuid
from typing import Any, Callable

from kickctl.backends.hardware.cell import NOISY_TRACKER, SELF_NOTED, Cell
from kickctl.backends.hardware.faults import Crash, Drop, Faults
from kickctl.backends.hardware.journal import Journal
from kickctl.backends.hardware.protocol import (MAX_MESSAGE, PROTOCOL_VERSION, BridgeError, LineReader,
                                                ProtocolError, auth_mac, encode, is_loopback)
from kickctl.backends.hardware.world import World
from kickctl.backends.tracking import TrackerModel

__all__ = ["EmulatedCell"]

log = logging.getLogger("kickctl.hardware.bridge")


class EmulatedCell:
    """A bridge serving the protocol for an emulated cell.

    Parameters
    ----------
    world_factory : callable
        Builds the :class:`~kickctl.backends.hardware.world.World`; called once, in the physics thread.
    host, port : str, int
        Address to listen on (port 0 picks a free one; see :attr:`address`).
    token : str, optional
        Shared secret clients must prove (HMAC of a nonce). Required for a
        non-loopback ``host``: without it, construction raises ``PermissionError``.
    tracker : TrackerModel
        The tracker model applied to the ball's true path.
    faults : Faults
    record : path, optional
        JSONL journal (:class:`~kickctl.backends.hardware.journal.Journal`): every request received,
        every result; reloaded at start so a restarted cell keeps its stored results. It must be
        writable (``OSError`` at construction otherwise).
    seed : int
        Root of the tracker noise; a trial's noise depends only on ``seed``, its
        trajectory and how many times that trajectory ran before on this cell.
    reset_time : float
        Seconds to put the ball back after a trial (``slow-reset`` fault overrides).
    max_message : int
        Longest request line (bytes) accepted; a longer one gets ``bad_request`` and the
        connection is closed (default the protocol's 64 MiB).

    What the cell received (:attr:`received`), its world, state and executions are the
    :class:`~kickctl.backends.hardware.cell.Cell`'s (:attr:`cell`).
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
        journal = Journal(record)   # fails now, not in a request thread, if it cannot be written
        self.record_path = journal.path
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._crashed = threading.Event()
        self._conns: set[socket.socket] = set()
        self.session = uuid.uuid4().hex[:8]
        self.cell = Cell(world_factory, tracker=tracker, faults=self.faults, journal=journal, seed=self.seed,
                         reset_time=reset_time)
        self.reset_time = self.cell.reset_time
        try:
            self._sock = socket.create_server((host, port), reuse_port=False)
        except OSError as exc:
            self.cell.close()            # the physics thread closes the world and ends
            raise OSError(f"cannot listen on {host}:{port}: {exc.strerror}") from None
        self._sock.settimeout(0.1)
        self.address = f"tcp://{host}:{self._sock.getsockname()[1]}"
        self.port = self._sock.getsockname()[1]
        self.cell.state = "ready"
        self._acceptor: threading.Thread | None = None

    # -- the cell's own (what it received, its world, state and executions), read through the server
    world = property(lambda self: self.cell.world)
    state = property(lambda self: self.cell.state)
    received = property(lambda self: self.cell.received)
    executions = property(lambda self: self.cell.executions)

    def describe(self) -> dict[str, Any]:
        return self.cell.describe()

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
        self.cell.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
        return False

    # -- threads -----------------------------------------------------------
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
                    self.cell.note({"type": None, "action": "bad_request", "reason": str(exc)})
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
                        reply = self.cell.dispatch(kind, msg)
                    out = {"seq": seq, "ok": True, **reply}
                except BridgeError as exc:
                    out = {"seq": seq, "ok": False, "error": {"code": exc.code, "message": exc.message}}
                if kind not in SELF_NOTED or not out["ok"] and out["error"]["code"] in ("bad_request", "unauthorized"):
                    # every request received goes to the journal (execute and the stops note their own)
                    self.cell.note({"type": kind if isinstance(kind, str) else None, "seq": seq,
                                    "action": "ok" if out["ok"] else out["error"]["code"]})
                if self.faults.delay:
                    time.sleep(self.faults.delay)
                conn.sendall(encode(out))
                if msg.get("type") == "bye":
                    break
        except Drop:
            log.warning("fault: dropping the connection")
        except Crash:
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

    def _hello(self, msg, nonce):
        if msg.get("protocol") != PROTOCOL_VERSION:
            raise BridgeError("version", f"bridge speaks protocol {PROTOCOL_VERSION}, "
                                         f"client sent {msg.get('protocol')!r}")
        return {"protocol": PROTOCOL_VERSION, "bridge": "kickctl emulated cell", "session": self.session,
                "auth_required": self.token is not None, "nonce": nonce}


def _close(s):
    try:
        s.close()
    except OSError:
        pass
