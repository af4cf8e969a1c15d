"""The kickctl bridge wire protocol: framing, messages, errors, addresses, tokens.

See ``docs/hardware-protocol.md`` for the specification. In short: one TCP
connection, newline-delimited JSON (one UTF-8 object per line, at most
:data:`MAX_MESSAGE` bytes), strictly request then reply. Every request has
``"type"`` and a client-chosen ``"seq"``; the reply echoes ``seq`` and has
``"ok": true`` plus fields, or ``"ok": false`` and ``"error": {"code", "message"}``.
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import json
import os
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from kickctl.address import AddressError, parse_host_port

__all__ = [
    "PROTOCOL_VERSION", "MAX_MESSAGE", "DEFAULT_PORT", "TOKEN_ENV", "ERROR_CODES", "BridgeError",
    "ProtocolError", "Address", "parse_address", "is_loopback", "read_token", "auth_mac",
    "send_message", "recv_message", "LineReader", "trajectory_digest",
]

PROTOCOL_VERSION = 1
MAX_MESSAGE = 64 * 1024 * 1024
DEFAULT_PORT = 47300
#: environment variable holding the shared token (never given on the command line)
TOKEN_ENV = "KICKCTL_BRIDGE_TOKEN"

#: error code -> meaning (the bridge's ``error.code`` is one of these)
ERROR_CODES = {
    "bad_request": "the message is not valid JSON or misses a required field",
    "unknown_type": "the request type is not part of this protocol version",
    "version": "the client's protocol version is not supported",
    "unauthorized": "a token is required and the client has not authenticated",
    "not_ready": "the cell is not ready for a trial (the ball is being put back)",
    "estopped": "the emergency stop is engaged; nothing moves until it is cleared",
    "refused": "the bridge's own limit check refused the trajectory",
    "conflict": "this trial id was already used for a different trajectory",
    "aborted": "the trial was aborted before it finished",
    "internal": "the bridge failed while handling the request",
}


class BridgeError(RuntimeError):
    """An error reply from the bridge (``code`` is a key of :data:`ERROR_CODES`)."""

    def __init__(self, code: str, message: str, reply: dict[str, Any] | None = None):
        super().__init__(f"bridge error {code}: {message}")
        self.code = code
        self.message = message
        self.reply = reply or {}


class ProtocolError(ConnectionError):
    """The peer broke the framing (over-long line, invalid JSON) or closed mid-message.

    ``resync`` is True when the bad line was consumed whole, so the next message can
    still be read (invalid JSON, too deeply nested, not an object); False when the
    stream cannot be trusted any more (a line over the size limit).
    """

    def __init__(self, message: str, *, resync: bool = False):
        super().__init__(message)
        self.resync = resync


# ---------------------------------------------------------------------------
# addresses and tokens
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Address:
    host: str
    port: int

    def __str__(self) -> str:
        return f"tcp://{self.host}:{self.port}"


def parse_address(text: str) -> Address:
    """Parse ``tcp://HOST:PORT`` (also ``HOST:PORT``; IPv6 as ``[::1]:PORT``); ``ValueError`` naming
    the bridge address and what is wrong with it (:func:`kickctl.address.parse_host_port`)."""
    try:
        return Address(*parse_host_port(text, scheme="tcp"))
    except AddressError as e:
        why = {"scheme": "only tcp:// is supported", "not_a_number": f"port {e.port!r} is not a number",
               "out_of_range": f"port {e.number} out of range"}.get(e.problem, "expected tcp://HOST:PORT")
        raise ValueError(f"bridge address {text!r}: {why}") from None


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and loopback IP addresses (127.0.0.0/8, ::1)."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def read_token(token_file: str | os.PathLike | None = None, *, env: dict[str, str] | None = None) -> str | None:
    """The shared token from ``token_file`` (first line, stripped) or ``$KICKCTL_BRIDGE_TOKEN``.

    Raises
    ------
    ValueError
        If the file cannot be read, is empty or readable by others (mode bits for
        group/other set), or the token is shorter than 16 characters.
    """
    env = os.environ if env is None else env
    if token_file is not None:
        path = Path(token_file)
        try:
            st = path.stat()
        except OSError as exc:
            raise ValueError(f"cannot read token file {path}: {exc.strerror}") from None
        if os.name == "posix" and st.st_mode & 0o077:
            raise ValueError(f"token file {path} is readable by others (mode {st.st_mode & 0o777:o}); "
                             "chmod 600 it")
        token = path.read_text(encoding="utf-8").splitlines()[0].strip() if path.stat().st_size else ""
        if not token:
            raise ValueError(f"token file {path} is empty")
    else:
        token = env.get(TOKEN_ENV, "").strip()
        if not token:
            return None
    if len(token) < 16:
        raise ValueError("the bridge token must be at least 16 characters")
    return token


def auth_mac(token: str, nonce: str) -> str:
    """The client's proof of the token: HMAC-SHA256(token, nonce), hex."""
    return hmac.new(token.encode(), nonce.encode(), hashlib.sha256).hexdigest()


def trajectory_digest(t, q) -> str:
    """A digest of a trajectory, to tell a retried request from a conflicting one."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(np.asarray(t, np.float64)).tobytes())
    h.update(np.ascontiguousarray(np.asarray(q, np.float64)).tobytes())
    return h.hexdigest()[:32]


# ---------------------------------------------------------------------------
# framing
# ---------------------------------------------------------------------------
def _default(obj):
    if isinstance(obj, np.ndarray):
        return _finite(obj) if obj.dtype.kind == "f" and not np.all(np.isfinite(obj)) else obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def encode(msg: dict[str, Any]) -> bytes:
    """One message as a line: compact JSON (non-finite numbers as null) plus newline."""
    try:            # the common case, all numbers finite: json's C encoder
        data = json.dumps(msg, separators=(",", ":"), default=_default, allow_nan=False)
    except ValueError:
        data = json.dumps(_finite(msg), separators=(",", ":"), default=_default, allow_nan=False)
    return data.encode("utf-8") + b"\n"


def _finite(obj):
    if isinstance(obj, float):
        return obj if obj == obj and obj not in (float("inf"), float("-inf")) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, np.ndarray):
        a = obj.astype(float)
        return [_finite(v) for v in a.tolist()]
    return obj


def send_message(sock: socket.socket, msg: dict[str, Any]) -> None:
    sock.sendall(encode(msg))


class LineReader:
    """Reads newline-delimited JSON messages from a socket, honouring its timeout."""

    def __init__(self, sock: socket.socket, max_message: int = MAX_MESSAGE):
        self.sock = sock
        self.buf = bytearray()
        self.max_message = int(max_message)

    def read(self) -> dict[str, Any]:
        """The next message. Raises ``ConnectionError`` on EOF, ``socket.timeout`` on timeout."""
        while True:
            i = self.buf.find(b"\n")
            if i >= 0:
                line = bytes(self.buf[:i])
                del self.buf[:i + 1]
                if len(line) > self.max_message:
                    raise ProtocolError(f"message longer than {self.max_message} bytes")
                try:
                    msg = json.loads(line.decode("utf-8"))
                except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                    raise ProtocolError(f"invalid JSON message: {exc}", resync=True) from None
                except RecursionError:
                    raise ProtocolError("invalid JSON message: nested too deeply", resync=True) from None
                if not isinstance(msg, dict):
                    raise ProtocolError("a message must be a JSON object", resync=True)
                return msg
            if len(self.buf) > self.max_message:
                raise ProtocolError(f"message longer than {self.max_message} bytes")
            chunk = self.sock.recv(1 << 16)
            if not chunk:
                raise ConnectionError("connection closed by peer")
            self.buf.extend(chunk)


def recv_message(reader: LineReader) -> dict[str, Any]:
    return reader.read()
