"""``kickctl bridge --emulate``: serve the emulated cell until interrupted (:func:`serve_cli`)."""

from __future__ import annotations

import signal
import sys
import threading

from kickctl.backends.hardware.cell import NOISY_TRACKER, QUIET_TRACKER
from kickctl.backends.hardware.faults import Faults
from kickctl.backends.hardware.protocol import DEFAULT_PORT, read_token
from kickctl.backends.hardware.server import EmulatedCell
from kickctl.backends.hardware.world import PyBulletWorld

__all__ = ["serve_cli"]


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
          f"(tracker noise {'on' if tracker_noise else 'off'}; {fl.describe()}"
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
