"""Faults an emulated cell injects to exercise the client's error handling (``kickctl bridge --fault``).

:class:`Faults` is what to inject, parsed from strings such as ``drop-after=3``; the cell asks it
what to do as a trial is executed (:meth:`Faults.cut`, :meth:`Faults.after`), and the server turns
:class:`Drop` and :class:`Crash` into a dropped connection and a stopped bridge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Faults", "Drop", "Crash"]


class Drop(Exception):
    """Close this connection without replying (fault injection)."""


class Crash(Exception):
    """Stop the whole bridge without replying (fault injection)."""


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

    def describe(self) -> str:
        """The faults as the ``--fault`` strings that give them (``no faults`` for none), for the bridge's
        start-up line: ``faults drop-after=2,5, delay=0.2``."""
        parts = ([f"drop-after={','.join(map(str, sorted(self.drop_after)))}"] if self.drop_after else []) + [
            f"{name}={value:g}" for name, value in (("delay", self.delay), ("estop-at", self.estop_at),
                                                     ("slow-reset", self.slow_reset),
                                                     ("crash-after", self.crash_after)) if value]
        return "faults " + ", ".join(parts) if parts else "no faults"

    def cut(self, execution: int) -> bool:
        """Whether the ``execution``-th execution engages the emergency stop halfway (``estop-at``)."""
        return self.estop_at == execution

    def after(self, execution: int, dropped: set[int]) -> None:
        """Once the ``execution``-th execution's reply is stored: raise :class:`Crash` (``crash-after``)
        or :class:`Drop` (``drop-after``, once per N: ``dropped`` holds the drops made, this one added)."""
        if self.crash_after == execution:
            raise Crash()
        if execution in self.drop_after and execution not in dropped:
            dropped.add(execution)
            raise Drop()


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
