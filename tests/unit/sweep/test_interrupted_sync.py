"""Ctrl-C inside a Dask client call: the user sees the sweep's lines, not distributed's traceback.

distributed 2026.11's ``sync`` schedules ``cancel()`` when a ``KeyboardInterrupt`` stops its
wait; when the interrupt lands before the coroutine has created its future, ``cancel()``
reads the unset variable and tornado logs a ``NameError`` traceback (seen in
``tests/integration/test_signals.py`` on a loaded machine). Here the race is made certain: the
loop is kept busy, so the coroutine has not run when the interrupt arrives.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time

import pytest
from distributed.utils import LoopRunner, sync

from cascadesweep.sweep.cluster import quiet_interrupted_sync


def _interrupt_before_the_coroutine_runs() -> None:
    # Python's own Ctrl-C handler, whatever an earlier test of this process left installed
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    runner = LoopRunner(asynchronous=False)
    runner.start()
    try:
        runner.loop.add_callback(time.sleep, 1.5)  # the loop is busy: sync's coroutine waits
        # a real SIGINT (Ctrl-C): it wakes the main thread's wait, as in a terminal
        threading.Timer(0.1, os.kill, (os.getpid(), signal.SIGINT)).start()

        async def never_started() -> None:
            return None

        with pytest.raises(KeyboardInterrupt):
            sync(runner.loop, never_started)
        time.sleep(1.8)  # the loop runs the coroutine's first step, then cancel()
    finally:
        runner.stop()
        signal.signal(signal.SIGINT, previous)


def test_an_interrupt_before_the_future_exists_logs_no_traceback(caplog):
    quiet_interrupted_sync()
    with caplog.at_level(logging.ERROR, logger="tornado.application"):
        _interrupt_before_the_coroutine_runs()
    assert [r for r in caplog.records if r.exc_info] == []


def test_other_errors_of_callbacks_are_still_logged(caplog):
    quiet_interrupted_sync()
    runner = LoopRunner(asynchronous=False)
    runner.start()
    try:

        def broken() -> None:
            raise NameError("name 'future' is not defined")  # not distributed's cancel()

        with caplog.at_level(logging.ERROR, logger="tornado.application"):
            runner.loop.add_callback(broken)
            time.sleep(0.3)
    finally:
        runner.stop()
    assert [type(r.exc_info[1]) for r in caplog.records if r.exc_info] == [NameError]
