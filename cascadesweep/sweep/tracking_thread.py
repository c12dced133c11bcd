"""The submitting client's MLflow calls, run in order on one background thread.

:class:`BackgroundTracker` wraps a :class:`~cascadesweep.sweep.tracking.SweepTracker`
(the one MLflow writer) so that tracking latency never delays a sweep.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from cascadesweep.sweep.plan import CellStatus, RunSpec
from cascadesweep.sweep.tracking import SweepTracker
from cascadesweep.tracking.outage import HEARTBEAT_S, request_give_up_seconds


class BackgroundTracker:
    """Runs a :class:`SweepTracker`'s calls in order on one background thread.

    The runner hands MLflow work to it and goes on: tracking latency never
    delays the sweep, except for :meth:`close`, which waits for the queue to
    drain (at most ``timeout`` seconds; what is left is caught up by the
    next submit or ``cascadesweep sync``).
    """

    def __init__(self, tracker: SweepTracker):
        import queue
        import threading

        self.tracker = tracker
        self._queue: queue.Queue[Any] = queue.Queue()
        self._thread = threading.Thread(target=self._work, name="cascadesweep-tracking")
        self._thread.daemon = True
        self._thread.start()

    def _work(self) -> None:
        import queue

        while True:
            try:
                item = self._queue.get(timeout=HEARTBEAT_S)
            except queue.Empty:
                self.tracker.heartbeat()
                continue
            if item is None:
                return
            fn, args = item
            try:
                fn(*args)
            except Exception as exc:  # pragma: no cover - SweepTracker guards its calls
                self.tracker._fail(exc)

    def _put(self, fn: Callable[..., Any], *args: Any) -> None:
        if self._thread.is_alive():
            self._queue.put((fn, args))

    @property
    def error(self) -> str | None:
        return self.tracker.error

    def begin(self, specs: Sequence[RunSpec], summaries: Mapping[str, Mapping[str, Any]]) -> None:
        """Start the tracker and catch MLflow up with the store."""

        def _begin(specs: Sequence[RunSpec], summaries: Mapping[str, Mapping[str, Any]]) -> None:
            if self.tracker.start(counts=store_counts(specs, summaries)):
                self.tracker.sync(specs, summaries)

        self._put(_begin, list(specs), dict(summaries))

    def log_cells(self, cells: Sequence[CellStatus]) -> None:
        self._put(self.tracker.log_cells, list(cells))

    def sync(self, specs: Sequence[RunSpec], summaries: Mapping[str, Mapping[str, Any]]) -> None:
        self._put(self.tracker.sync, list(specs), dict(summaries))

    def log_sweep_metrics(self, metrics: Mapping[str, float], step: int = 0) -> None:
        self._put(self.tracker.log_sweep_metrics, dict(metrics), step)

    def finish(self, status: str = "FINISHED") -> None:
        self._put(self.tracker.finish, status)

    def close(self, timeout: float | None = None) -> bool:
        """Wait for the queued calls; False when they did not finish within ``timeout``.

        The default waits for one request to give up
        (:func:`request_give_up_seconds`) plus 10 s; what is left then is
        dropped (``error`` says so) and caught up by ``cascadesweep sync``.
        """
        if timeout is None:
            timeout = request_give_up_seconds() + 10.0
        self._queue.put(None)
        self._thread.join(timeout)
        if self._thread.is_alive():
            self.tracker.error = self.tracker.error or (
                f"tracking calls still pending after {timeout:.0f} s were dropped"
            )
            self.tracker.echo(
                f"tracking still busy after {timeout:.0f} s; left to `cascadesweep sync`"
            )
            return False
        return True


def store_counts(
    specs: Sequence[RunSpec], summaries: Mapping[str, Mapping[str, Any]]
) -> dict[str, float]:
    """runs_done, runs_planned and avalanches of a plan, from the store's summaries."""
    done = [s.key for s in specs if s.key in summaries]
    avalanches = sum(int(sum(summaries[k].get("n_avalanches", []))) for k in done)
    return {"runs_done": len(done), "runs_planned": len(specs), "avalanches": avalanches}
