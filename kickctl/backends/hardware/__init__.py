"""The hardware backend: a bridge client with a safety envelope, robust motion capture, an emulated cell.

Modules
-------
protocol   wire format, message types, error codes, addresses, tokens (docs/hardware-protocol.md)
envelope   the safety envelope every trajectory passes before it is sent
mocap      robust goal-plane crossing from raw tracker frames (the tracker model and the
           plain fit are kickctl.backends.tracking's)
client     BridgeClient: timeouts, reconnection with backoff, idempotent trials
backend    HardwareBackend (``--backend hardware``), stand task only
emulator   the emulated cell's names, served from its parts:
  server   EmulatedCell: the socket, hello and auth, a thread per connection
  cell     the cell's state machine, trials and tracker (Cell)
  world    what stands behind the cell (World, PyBulletWorld)
  journal  the JSONL journal of requests and results (Journal)
  faults   the faults it injects (Faults)
  serve    ``kickctl bridge --emulate`` (serve_cli)
"""

from kickctl.backends.hardware.backend import HardwareBackend
from kickctl.backends.hardware.client import BridgeClient, BridgeUnavailable, EmergencyStop
from kickctl.backends.hardware.envelope import LBR4_LIMITS, EnvelopeCheck, SafetyEnvelope, Workspace
from kickctl.backends.hardware.mocap import fit_flight
from kickctl.backends.hardware.protocol import BridgeError
from kickctl.backends.limits import JointLimits
from kickctl.backends.tracking import FlightFit, TrackerModel, plain_fit

__all__ = ["HardwareBackend", "BridgeClient", "BridgeUnavailable", "EmergencyStop", "BridgeError",
           "SafetyEnvelope", "EnvelopeCheck", "JointLimits", "Workspace", "LBR4_LIMITS",
           "FlightFit", "TrackerModel", "fit_flight", "plain_fit"]
