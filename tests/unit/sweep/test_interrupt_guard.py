"""The submission's signal guard: SIGTERM is handled as Ctrl-C, a second signal only says so,
and a signal that lands inside a finalizer is not lost (there, or in `ui`'s server wait).

Real signals sent to this process (``os.kill``); the guard restores the
previous handlers on the way out.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from cascadesweep.sweep.runner import interrupt_guard
from cascadesweep.sweep.ui import serve_ui


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_the_first_signal_interrupts_and_is_recorded(sig: signal.Signals) -> None:
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    notes: list[str] = []
    with pytest.raises(KeyboardInterrupt), interrupt_guard(notes.append) as received:
        os.kill(os.getpid(), sig)
        for _ in range(1000):
            pass
    assert received == [sig]
    assert notes == []
    assert {s: signal.getsignal(s) for s in before} == before


def test_a_second_signal_while_stopping_is_a_note() -> None:
    notes: list[str] = []
    with interrupt_guard(notes.append) as received:
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):
                pass
        except KeyboardInterrupt:
            os.kill(os.getpid(), signal.SIGINT)  # while cleaning up: no second interrupt
            for _ in range(1000):
                pass
    assert received == [signal.SIGTERM]
    assert len(notes) == 1 and "already stopping" in notes[0]


class _SignalledInFinalizer:
    """Sends ``sig`` to this process from its ``__del__`` and stays there 50 ms, so the
    handler runs inside the finalizer (as when Ctrl-C lands in a Dask future's ``__del__``)."""

    def __init__(self, sig: signal.Signals) -> None:
        self.sig = sig

    def __del__(self) -> None:
        os.kill(os.getpid(), self.sig)
        for _ in range(50):
            time.sleep(0.001)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_inside_a_finalizer_still_interrupts(sig: signal.Signals) -> None:
    notes: list[str] = []
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt), interrupt_guard(notes.append) as received:
        _SignalledInFinalizer(sig)  # no reference kept: __del__ runs at once
        threading.Event().wait(10)  # the sweep's loop, blocked until its next run ends
    # raised in the finalizer, the interrupt was dropped and the wait ran its 10 s
    assert time.monotonic() - t0 < 5
    assert received == [sig]
    assert notes == []


def test_ui_stops_its_server_on_a_signal_inside_a_finalizer() -> None:
    servers: list[subprocess.Popen] = []

    def on_ready(server: subprocess.Popen) -> None:
        servers.append(server)
        _SignalledInFinalizer(signal.SIGTERM)
        time.sleep(10)  # waiting for the server to answer

    t0 = time.monotonic()
    code = serve_ui([sys.executable, "-c", "import time; time.sleep(60)"], on_ready)
    # dropped in the finalizer, the signal would leave serve_ui waiting out the 60 s server
    assert time.monotonic() - t0 < 5
    assert code == 128 + signal.SIGTERM
    assert servers[0].poll() is not None
