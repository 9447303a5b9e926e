"""SIGTERM and Ctrl-C as exceptions that cannot be lost, so that ``finally`` and ``with`` blocks release a
sweep's workers.

Python's default for SIGTERM ends the process at once, running no cleanup: pool workers stay behind and a
cluster's tasks stay queued until the scheduler notices the lost client. And an exception a signal handler
raises while the main thread happens to run a ``__del__`` method or a weakref callback (a finaliser of the
pool, of a result, of a file) is printed as "Exception ignored" and dropped, so a Ctrl-C can go unheard.
Here the handler also records the signal, and the run's loop checks the record after every result.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

Handler = Callable[[int, FrameType | None], Any] | int | None
"""What ``signal.getsignal`` returns."""

#: the signals turned into exceptions, each with the handlers that mean "nobody else has claimed it"
STOP_SIGNALS = {
    signal.SIGTERM: (signal.SIG_DFL, None),
    signal.SIGINT: (signal.default_int_handler,),
}


def _stop_exception(signum: int) -> BaseException:
    """What each signal raises: Ctrl-C its usual ``KeyboardInterrupt``, SIGTERM ``SystemExit(143)``."""
    return KeyboardInterrupt() if signum == signal.SIGINT else SystemExit(128 + signum)


@contextmanager
def stop_on_signals() -> Iterator[Callable[[], None]]:
    """Within the block SIGTERM raises ``SystemExit(143)`` and SIGINT ``KeyboardInterrupt`` in the main thread;
    the yielded ``check()`` raises the first one received again, for where the handler's raise was dropped.

    Leaves a signal alone off the main thread (only it may set handlers) or where someone else installed a
    handler for it.
    """
    received: list[int] = []

    def handle(signum: int, frame: FrameType | None) -> None:
        received.append(signum)
        raise _stop_exception(signum)

    def check() -> None:
        if received:
            raise _stop_exception(received[0])

    installed: dict[signal.Signals, Handler] = {}
    if threading.current_thread() is threading.main_thread():
        for signum, unclaimed in STOP_SIGNALS.items():
            previous = signal.getsignal(signum)
            if previous in unclaimed:
                installed[signum] = previous
                signal.signal(signum, handle)
    try:
        yield check
    finally:
        for signum, previous in installed.items():
            signal.signal(signum, signal.SIG_DFL if previous is None else previous)
