"""Signal handlers that raise ``KeyboardInterrupt`` without losing a signal to a finalizer.

A Python signal handler runs in the main thread between two bytecodes, wherever that thread
is, also inside a ``__del__`` (a Dask future's, a socket's). An exception raised there is
printed as "Exception ignored in ..." and dropped: the interrupt is lost and the command goes
on as if no Ctrl-C or SIGTERM had come. :func:`deferred_from_finalizer` lets a handler notice
that and have the signal delivered again once the finalizer has returned.
"""

from __future__ import annotations

import signal
import threading
from typing import Any

__all__ = ["deferred_from_finalizer"]

#: Seconds before a signal that landed inside a finalizer is delivered again.
REDELIVER_AFTER_S = 0.01


def deferred_from_finalizer(signum: int, frame: Any) -> bool:
    """Whether ``frame`` runs inside a ``__del__``; if so, ``signum`` comes again shortly.

    A handler returns at once when this is true: the signal is then sent to the main thread
    again :data:`REDELIVER_AFTER_S` later (``signal.pthread_kill``: a real signal, so that it
    also interrupts a blocking wait there, which ``_thread.interrupt_main`` would not), until
    it lands outside a finalizer.
    """
    while frame is not None:
        if frame.f_code.co_name == "__del__":
            main = threading.main_thread().ident
            timer = threading.Timer(REDELIVER_AFTER_S, signal.pthread_kill, args=(main, signum))
            timer.daemon = True
            timer.start()
            return True
        frame = frame.f_back
    return False
