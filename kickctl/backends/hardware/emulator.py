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

The emulator in parts, every name served here too:

=============  =================================================================
``server``     :class:`EmulatedCell`: the socket, hello and auth, one thread per connection
``cell``       the cell's state machine, its trials and its tracker (``Cell``, ``TRACKER_FRAME``,
               ``NOISY_TRACKER``, ``QUIET_TRACKER``)
``world``      what stands behind the cell: :class:`World`, :class:`PyBulletWorld`
``journal``    the JSONL journal of requests and results (``Journal``)
``faults``     :class:`Faults` to inject (``--fault``)
``serve``      ``kickctl bridge --emulate`` (:func:`serve_cli`)
=============  =================================================================
"""

from __future__ import annotations

from kickctl.backends.hardware.cell import NOISY_TRACKER, QUIET_TRACKER, TRACKER_FRAME
from kickctl.backends.hardware.faults import Faults
from kickctl.backends.hardware.serve import serve_cli
from kickctl.backends.hardware.server import EmulatedCell
from kickctl.backends.hardware.world import PyBulletWorld, World

__all__ = ["Faults", "World", "PyBulletWorld", "EmulatedCell", "serve_cli", "TRACKER_FRAME",
           "NOISY_TRACKER", "QUIET_TRACKER"]
