"""Run a function with a wall-clock limit: ``call_with_time_limit(fn, seconds)``.

Python threads cannot be killed, and tracing JAX in a subprocess would pay
JAX's import and the env's compilation again for every candidate. So:

* in the main thread on POSIX, ``signal.setitimer`` raises
  :class:`TraceTimeout` inside ``fn`` when time is up. The signal is handled
  between Python bytecodes, so a single long C call (one huge big-int
  operation, an XLA compilation) finishes first; the sandbox's static rules
  (no ``while``, bounded loops, no recursion, size-checked ``* ** << +`` on
  Python objects, jaxpr size limits) keep those short;
* elsewhere (another thread, Windows) ``fn`` runs in a daemon thread that is
  waited for ``seconds``; on timeout it is abandoned, still running, and
  :class:`TraceTimeout` is raised. The static rules bound how long it can go on.
"""

from __future__ import annotations

import signal
import threading
import time
from typing import Any, Callable


class TraceTimeout(Exception):
    pass


def _can_use_signal() -> bool:
    return hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()


def call_with_time_limit(fn: Callable[[], Any], seconds: float) -> Any:
    if seconds <= 0:
        raise ValueError(f"time limit must be > 0 seconds, got {seconds!r}")
    if _can_use_signal():
        return _with_signal(fn, seconds)
    return _with_thread(fn, seconds)


def _with_signal(fn: Callable[[], Any], seconds: float) -> Any:
    fired = []

    def on_alarm(signum, frame):
        fired.append(True)
        raise TraceTimeout(f"took longer than {seconds:g} s")

    start = time.monotonic()
    previous_handler = signal.signal(signal.SIGALRM, on_alarm)
    previous_timer = signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        return fn()
    except BaseException as err:
        if fired and not isinstance(err, TraceTimeout):
            raise TraceTimeout(f"took longer than {seconds:g} s") from err
        raise
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous_handler)
        if previous_timer[0] > 0:  # someone else's timer was running: give it back
            remaining = previous_timer[0] - (time.monotonic() - start)
            signal.setitimer(signal.ITIMER_REAL, max(remaining, 1e-3), previous_timer[1])


def _with_thread(fn: Callable[[], Any], seconds: float) -> Any:
    box: dict[str, Any] = {}

    def target():
        try:
            box["result"] = fn()
        except BaseException as err:  # re-raised in the caller
            box["error"] = err

    worker = threading.Thread(target=target, name="reward-trace", daemon=True)
    worker.start()
    worker.join(seconds)
    if worker.is_alive():
        raise TraceTimeout(f"took longer than {seconds:g} s (the tracing thread is abandoned, not killed)")
    if "error" in box:
        raise box["error"]
    return box["result"]
