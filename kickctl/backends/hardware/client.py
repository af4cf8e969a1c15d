"""The bridge client: requests with timeouts, reconnection with backoff, idempotent trials.

A lost connection (timeout, reset, a restarted bridge) never loses or repeats a
trial: the client reconnects with exponential backoff (status lines on the
``kickctl.hardware`` logger and the ``on_status`` callback) and re-sends the
*same* ``execute`` request with the same trial id; the bridge returns its stored
result for an id it already executed.

Every wait (reconnection backoff, polling for the ball, a reply other than an
``execute`` result) looks at the process-wide stop request of
:mod:`kickctl.stopping` every 0.1-0.2 s and raises
:class:`~kickctl.stopping.StopRequested` when SIGINT or SIGTERM asked for one; a
new ``execute`` is never sent once a stop is requested, while the reply to one
already sent is awaited (its timeout bounds it) so the kick is recorded. A
missing or wrong token is not retried: :class:`BridgeAuthError` at once.
"""

from __future__ import annotations

import logging
import socket
import time
from typing import Any, Callable

import numpy as np

from kickctl import stopping
from kickctl.backends.hardware.protocol import (
    PROTOCOL_VERSION, Address, BridgeError, LineReader, auth_mac, encode, is_loopback, parse_address,
)

__all__ = ["BridgeClient", "EmergencyStop", "BridgeUnavailable", "BridgeAuthError"]

log = logging.getLogger("kickctl.hardware")


class EmergencyStop(RuntimeError):
    """The cell's emergency stop is engaged: the run must stop (a person clears it)."""


class BridgeUnavailable(ConnectionError):
    """The bridge could not be reached within ``give_up_after`` seconds."""


#: how to give the client a token, for messages
TOKEN_HOW = ("put it in a file only you can read (chmod 600) and pass --set backend_options.token_file=FILE, "
             "or set KICKCTL_BRIDGE_TOKEN")


class BridgeAuthError(BridgeError, ValueError):
    """The bridge wants a token the client lacks, or refused the one it gave (code ``unauthorized``).

    Never retried: waiting does not make a token appear. A ``ValueError`` too (bad input: exit 2).
    """

    def __init__(self, message: str):
        super().__init__("unauthorized", message)

    def __str__(self) -> str:
        return self.message


class BridgeClient:
    """A connection to a kickctl bridge.

    Parameters
    ----------
    address : str
        ``tcp://HOST:PORT``.
    token : str, optional
        Shared token; required (``PermissionError``) for a non-loopback host.
    timeout : float
        Seconds to wait for any reply (``execute`` adds the trajectory's
        duration and the cell's result window).
    connect_timeout : float
        Seconds to wait for a TCP connection.
    backoff : (float, float)
        First and largest wait (s) between reconnection attempts; doubles each time.
    give_up_after : float or None
        Stop retrying (``BridgeUnavailable``) after this many seconds without a
        connection; ``None`` waits for the bridge indefinitely (a hardware run
        pauses until the cell is back).
    on_status : callable, optional
        ``on_status(kind, message)`` for status lines: kind is ``"lost"``,
        ``"reconnected"``, ``"waiting"`` (for the ball to be put back) or ``"ready"``.
    poll_interval : float
        Seconds between status polls while the cell is not ready.
    """

    def __init__(self, address: str, *, token: str | None = None, timeout: float = 10.0,
                 connect_timeout: float = 3.0, backoff: tuple[float, float] = (0.1, 5.0),
                 give_up_after: float | None = None,
                 on_status: Callable[[str, str], None] | None = None, poll_interval: float = 0.2):
        self.address: Address = parse_address(address)
        if not is_loopback(self.address.host) and not token:
            raise BridgeAuthError(f"bridge {self.address} is not on loopback: a token is required and none "
                                  f"was given; {TOKEN_HOW}")
        self.token = token
        self.timeout = float(timeout)
        self.connect_timeout = float(connect_timeout)
        self.backoff = (float(backoff[0]), float(backoff[1]))
        self.give_up_after = give_up_after
        self.on_status = on_status
        self.poll_interval = float(poll_interval)
        self._sock: socket.socket | None = None
        self._reader: LineReader | None = None
        self._seq = 0
        self.hello: dict[str, Any] | None = None
        self.cell: dict[str, Any] | None = None
        self.reconnects = 0

    # -- status lines --------------------------------------------------------
    def _say(self, kind: str, message: str, level: int = logging.WARNING) -> None:
        log.log(level, "%s", message)
        if self.on_status is not None:
            self.on_status(kind, message)

    # -- connection ------------------------------------------------------------
    @property
    def connected(self) -> bool:
        return self._sock is not None

    def connect(self) -> dict[str, Any]:
        """Open a connection, handshake, authenticate, fetch the cell's description."""
        self.close()
        sock = socket.create_connection((self.address.host, self.address.port), timeout=self.connect_timeout)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock, self._reader = sock, LineReader(sock)
        try:
            hello = self._call("hello", {"protocol": PROTOCOL_VERSION, "client": "kickctl"})
            if hello.get("auth_required"):
                if not self.token:
                    raise BridgeAuthError(f"bridge {self.address} requires a token and none was given; {TOKEN_HOW}")
                try:
                    self._call("auth", {"mac": auth_mac(self.token, hello["nonce"])})
                except BridgeError as exc:
                    if exc.code != "unauthorized":
                        raise
                    raise BridgeAuthError(f"bridge {self.address} refused the token ({exc.message}): give the "
                                          "token the bridge was started with (backend_options.token_file=FILE "
                                          "or KICKCTL_BRIDGE_TOKEN)") from None
            cell = self._call("describe", {})["cell"]
        except BaseException:
            self.close()
            raise
        if self.cell is not None and _limits_of(cell) != _limits_of(self.cell):
            log.warning("bridge %s: the cell's limits changed on reconnection", self.address)
        self.hello, self.cell = hello, cell
        return cell

    def close(self) -> None:
        if self._sock is not None:
            try:
                self._sock.close()
            except OSError:
                pass
        self._sock = self._reader = None

    def _call(self, kind: str, fields: dict[str, Any], timeout: float | None = None, *,
              stoppable: bool = True) -> dict[str, Any]:
        """One request on the open connection. Raises BridgeError for an error reply,
        ConnectionError / TimeoutError when the connection fails, and (``stoppable``)
        StopRequested if a stop is requested while waiting for the reply."""
        if self._sock is None:
            raise ConnectionError("not connected")
        self._seq += 1
        seq = self._seq
        limit = self.timeout if timeout is None else timeout
        deadline = time.monotonic() + limit
        self._sock.settimeout(limit)
        try:
            self._sock.sendall(encode({"type": kind, "seq": seq, **fields}))
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise socket.timeout
                self._sock.settimeout(min(left, 2 * stopping.POLL) if stoppable else left)
                try:
                    reply = self._reader.read()     # a partial line stays buffered across timeouts
                except socket.timeout:
                    if stoppable and stopping.requested():
                        self.close()
                        raise stopping.StopRequested(f"stop requested while waiting for {kind!r}") from None
                    continue
                if reply.get("seq") == seq:
                    break
                # a late reply to an earlier, timed-out request: skip it
        except socket.timeout:
            self.close()
            raise TimeoutError(f"no reply to {kind!r} from {self.address} within "
                               f"{self.timeout if timeout is None else timeout:g} s") from None
        except (ConnectionError, OSError) as exc:
            self.close()
            raise ConnectionError(f"connection to {self.address} lost: {exc}") from None
        if not reply.get("ok"):
            err = reply.get("error") or {}
            raise BridgeError(str(err.get("code", "internal")), str(err.get("message", "")), reply)
        return reply

    def _reconnect(self, context: str) -> None:
        """Reconnect with exponential backoff (pausing the caller)."""
        wait, t0, attempt = self.backoff[0], time.monotonic(), 0
        was_connected = self.cell is not None
        while True:
            attempt += 1
            stopping.check(f"reconnecting to bridge {self.address}")
            try:
                self.connect()
            except (ConnectionError, TimeoutError, OSError) as exc:
                elapsed = time.monotonic() - t0
                if self.give_up_after is not None and elapsed >= self.give_up_after:
                    raise BridgeUnavailable(f"bridge {self.address} unreachable for {elapsed:.1f} s "
                                            f"({context}): {exc}") from None
                self._say("lost", f"bridge {self.address} unreachable ({exc}); run paused, "
                                  f"{context}; retrying in {wait:.1f} s (attempt {attempt})")
                stopping.sleep(wait, f"reconnecting to bridge {self.address}")
                wait = min(wait * 2, self.backoff[1])
                continue
            if not was_connected and attempt == 1:
                return                      # a first connection that simply worked
            self.reconnects += int(was_connected)
            self._say("reconnected", f"bridge {self.address} is back ({context}); resuming")
            return

    def request(self, kind: str, timeout: float | None = None, **fields) -> dict[str, Any]:
        """A request that survives connection loss: reconnect and send it again.

        Only for requests that are safe to repeat (all of this protocol's are:
        ``execute`` is idempotent by trial id).
        """
        while True:
            if self._sock is None:
                self._reconnect(f"{kind} pending")
            if kind == "execute":       # never start a kick once a stop is requested
                stopping.check("about to send a trial")
            try:
                return self._call(kind, fields, timeout, stoppable=kind != "execute")
            except (ConnectionError, TimeoutError) as exc:
                self._say("lost", f"bridge {self.address}: {exc}; run paused, reconnecting "
                                  f"({kind} will be re-sent)")
                self._reconnect(f"{kind} pending")

    # -- high-level requests ---------------------------------------------------
    def describe(self) -> dict[str, Any]:
        if self.cell is None:
            self.request("status")
        return self.cell

    def status(self) -> dict[str, Any]:
        return self.request("status")

    def wait_ready(self) -> dict[str, Any]:
        """Poll until the cell is ready; says so while the ball is being put back."""
        said = False
        while True:
            st = self.status()
            state = st.get("state")
            if state == "ready":
                if said:
                    self._say("ready", f"bridge {self.address}: ball back, cell ready", level=logging.INFO)
                return st
            if state == "estopped":
                raise EmergencyStop(f"bridge {self.address}: emergency stop engaged; clear it at the cell, "
                                    "then resume the run")
            if not said:
                self._say("waiting", f"bridge {self.address}: {st.get('message', state)} ...")
                said = True
            stopping.sleep(self.poll_interval, f"waiting for bridge {self.address} to be ready")

    def execute(self, trial_id: str, t, q, *, duration: float = 0.0) -> dict[str, Any]:
        """Execute a trajectory once (retrying the same id across reconnections).

        Returns the bridge's result (``tracker``, ``joints``, ``robot``, ``status``,
        ``duplicate``). Raises :class:`EmergencyStop` when the stop is engaged.
        """
        window = float((self.cell or {}).get("result_window", 1.5))
        timeout = self.timeout + duration + window
        while True:
            self.wait_ready()
            try:
                return self.request("execute", timeout=timeout, trial_id=trial_id,
                                    t=np.asarray(t, float).tolist(), q=np.asarray(q, float).tolist())
            except BridgeError as exc:
                if exc.code == "not_ready":
                    continue
                if exc.code == "estopped":
                    raise EmergencyStop(f"bridge {self.address}: {exc.message}; trial {trial_id} did not "
                                        "complete. Clear the stop at the cell, then resume the run") from None
                raise

    def estop(self) -> dict[str, Any]:
        return self.request("estop")

    def abort(self, trial_id: str | None = None) -> dict[str, Any]:
        return self.request("abort", trial_id=trial_id)


def _limits_of(cell: dict[str, Any]):
    return (cell.get("joints"), cell.get("controller_rate_hz"), cell.get("workspace"))
