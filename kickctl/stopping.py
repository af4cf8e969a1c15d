"""A process-wide stop request, for code that waits.

SIGINT and SIGTERM are delivered to the whole process, so the stop they ask for
is the process's too: :class:`kickctl.training.StopFlag` (the CLI's handler)
sets it here, and code that can wait for a long time -- the hardware client's
reconnection, ready-polling and reply loops -- polls it through :func:`sleep`
and :func:`check`, so that one signal stops a run in every state, waiting and
retrying included. Episodes otherwise stop between trials (``should_stop``).
"""

from __future__ import annotations

import threading
import time

__all__ = ["StopRequested", "request", "clear", "requested", "check", "sleep"]

_event = threading.Event()

#: how often a waiting loop looks at the stop request (s)
POLL = 0.1


class StopRequested(KeyboardInterrupt):
    """A stop was requested (SIGINT or SIGTERM) while waiting: unwind and record ``interrupted``.

    A :class:`KeyboardInterrupt`, so that code which does not know it treats it as Ctrl-C.
    """


def request() -> None:
    _event.set()


def clear() -> None:
    _event.clear()


def requested() -> bool:
    return _event.is_set()


def check(what: str = "waiting") -> None:
    """Raise :class:`StopRequested` if a stop was requested."""
    if _event.is_set():
        raise StopRequested(f"stop requested while {what}")


def sleep(seconds: float, what: str = "waiting") -> None:
    """Sleep ``seconds``, looking at the stop request every :data:`POLL` s; raise
    :class:`StopRequested` as soon as one is made."""
    end = time.monotonic() + max(0.0, float(seconds))
    while True:
        check(what)
        left = end - time.monotonic()
        if left <= 0:
            return
        time.sleep(min(POLL, left))
