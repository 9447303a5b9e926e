"""A stop is never lost (backend.compute.signals): an exception a signal handler raises inside a finaliser is
dropped by Python, so the run checks for a received stop after every result."""

from __future__ import annotations

import os
import signal
import time

import pytest

from backend.compute import Compute, run_jobs
from backend.compute.signals import stop_on_signals


class _SignalInFinaliser:
    """Sends ``signum`` to this process from ``__del__``, so the handler runs there and its exception is
    printed as "Exception ignored" and dropped, as it can be when a pool's or a file's finaliser runs."""

    def __init__(self, signum: int) -> None:
        self.signum = signum

    def __del__(self) -> None:
        os.kill(os.getpid(), self.signum)
        time.sleep(0.5)  # the handler runs inside this call


def _job_that_drops_a_signal(job: tuple[int, int]) -> int:
    index, signum = job
    if index == 2:
        _SignalInFinaliser(signum)  # dropped at once: its __del__ runs here
    return index


@pytest.fixture
def default_handlers():
    """Python's own handlers, as a sweep's process starts with, restored after the test."""
    saved = {signum: signal.getsignal(signum) for signum in (signal.SIGINT, signal.SIGTERM)}
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    yield
    for signum, handler in saved.items():
        signal.signal(signum, handler)


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # the drop itself
@pytest.mark.parametrize(("signum", "stops_with"), [(signal.SIGINT, KeyboardInterrupt), (signal.SIGTERM, SystemExit)])
def test_a_stop_dropped_in_a_finaliser_still_ends_the_run(default_handlers, signum, stops_with):
    jobs = [(index, signum) for index in range(6)]
    with pytest.raises(stops_with) as stopped:
        run_jobs(_job_that_drops_a_signal, jobs, Compute(workers=1))
    if stops_with is SystemExit:
        assert stopped.value.code == 128 + signal.SIGTERM


def test_the_handlers_are_restored_and_left_alone_where_claimed(default_handlers):
    def claimed(signum, frame):
        raise AssertionError("not ours")

    signal.signal(signal.SIGTERM, claimed)
    with stop_on_signals() as stop_requested:
        assert signal.getsignal(signal.SIGTERM) is claimed  # someone else's: left alone
        assert signal.getsignal(signal.SIGINT) is not signal.default_int_handler
        stop_requested()  # nothing received: nothing raised
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert signal.getsignal(signal.SIGTERM) is claimed
