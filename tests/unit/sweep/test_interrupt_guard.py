"""The submission's signal guard: SIGTERM is handled as Ctrl-C, a second signal only says so.

Real signals sent to this process (``os.kill``); the guard restores the
previous handlers on the way out.
"""

from __future__ import annotations

import os
import signal

import pytest

from cascadesweep.sweep.runner import interrupt_guard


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
