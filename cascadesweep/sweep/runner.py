"""Submit a sweep: only missing runs, with progress, retries, resume and tracking.

The client plans the sweep, skips every run already complete in the store,
and submits one Dask task per missing :class:`~cascadesweep.sweep.plan.RunSpec`
(task key ``cascadesweep-run-<run key>``, ``retries`` from the sweep file).
A task (:func:`execute_run`, on a worker) simulates and writes its run
atomically to the store, and returns the run's small summary; workers never
talk to MLflow. The client updates the progress bar (runs, avalanches, ETA),
logs each (L, eta) group's cells to MLflow when the group completes, plans
more seeds for cells with a target number of avalanches, and finally brings
the tracking up to date with the store.

Ctrl-C (or SIGTERM, as a batch system or ``kill`` sends it) cancels the
pending tasks and leaves the store consistent: complete runs are complete,
half-written ones are invisible temporaries, and the leases of workers killed
on the way out are removed. Submitting
the same file again resumes; nothing complete is recomputed. Under
:func:`interrupt_guard` a second Ctrl-C while stopping prints a note instead
of cutting the clean-up short; :func:`count_stored` counts what the store
really holds once the cluster is closed.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from cascadesweep.credentials import redact
from cascadesweep.errors import CascadesweepError, StoreError
from cascadesweep.model import SimulationParams
from cascadesweep.storage.store import RunStore
from cascadesweep.summary import run_summary
from cascadesweep.sweep.config import SweepConfig
from cascadesweep.sweep.interrupts import deferred_from_finalizer
from cascadesweep.sweep.plan import RunSpec, plan_group, plan_runs, summarize_cells
from cascadesweep.sweep.stored import verify_run_summary
from cascadesweep.sweep.tracking import SweepTracker
from cascadesweep.sweep.tracking_thread import BackgroundTracker, store_counts

if TYPE_CHECKING:
    from distributed import Client

TASK_PREFIX = "cascadesweep-run-"


class _WithReport(CascadesweepError):
    def __init__(self, message: str, report: SweepReport):
        super().__init__(message)
        self.report = report


class SweepFailed(_WithReport):
    """Some runs failed after their retries (the others are stored); ``.report``."""


class SweepInterrupted(_WithReport):
    """The client was interrupted; the store is consistent, re-submit to resume; ``.report``."""


@dataclass
class SweepReport:
    """What one submission did."""

    name: str
    planned: int = 0
    already_done: int = 0
    computed: list[str] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    avalanches: int = 0
    kernel_seconds: float = 0.0
    wall_seconds: float = 0.0
    interrupted: bool = False
    tracking_error: str | None = None
    #: run key -> (worker address, kernel seconds) of every run computed now
    tasks: dict[str, tuple[str, float]] = field(default_factory=dict)
    #: every run key planned so far (top-ups included)
    planned_keys: set[str] = field(default_factory=set)
    #: runs of ``planned_keys`` the store holds, counted after the cluster closed
    #: (:func:`submit_sweep`; what ``status`` shows)
    stored: int = 0
    #: the signal that interrupted the submission (SIGINT for Ctrl-C, or SIGTERM)
    signum: int = int(signal.SIGINT)

    @property
    def done(self) -> int:
        return self.already_done + len(self.computed) + len(self.reused)


#: Seconds between looks at a run that another client's worker is computing.
LEASE_POLL_S = 2.0
#: Seconds to wait before each further attempt at writing a simulated run (a full disk, ...).
WRITE_RETRY_S = (1.0, 3.0)
#: Runs simulated by this worker process that could not be written, kept (run key ->
#: catalogue, at most :data:`UNWRITTEN_MAX`) so that a later task retries only the write.
_UNWRITTEN: dict[str, Any] = {}
UNWRITTEN_MAX = 64
#: Temporaries older than this at submit are a killed writer's (a write takes seconds).
STALE_TEMPORARY_S = 3600.0


def execute_run(
    params: SimulationParams,
    key: str,
    store_url: str,
    chunk_steps: int,
    storage_options: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Worker task: simulate one run and store it; return its summary.

    A run found complete in the store is not recomputed (a duplicate or
    resubmitted task); ``computed`` in the result says which happened. A run
    that cannot be written (a full disk, a store gone read-only) is not
    simulated again: the write is retried (:data:`WRITE_RETRY_S`), and when it
    still fails the result is ``{"computed": True, "write_error": ...}`` (no
    exception, so no worker traceback and no Dask retry re-simulating it) and
    the catalogue stays in this worker's memory for the next submission. The
    computation is claimed with a lease in the store (:meth:`RunStore.claim`),
    so a second client submitting the same sweep waits for the first's run
    instead of computing it again; a dead holder's lease is taken over.
    ``storage_options`` are the store's fsspec options (the sweep's ``store_options``).
    """
    from cascadesweep.model import simulate

    store = RunStore(store_url, storage_options)
    if not store.exists():
        raise StoreError(
            f"the store {store_url} is not visible from worker {_worker_address() or '?'}: "
            "the submitting client created it, so this worker does not share it (a memory:// "
            "store lives in one process; a local path needs a file system the workers share)"
        )
    while True:
        marker = store.read_marker(key)
        if marker is not None:
            return {**marker["summary"], "computed": False}
        lease = store.claim(key)
        if lease is not None:
            break
        time.sleep(LEASE_POLL_S)
    try:
        ds = _UNWRITTEN.pop(key, None)
        rewritten = ds is not None
        if ds is None:
            ds = simulate(
                params,
                run_key=key,
                chunk_steps=chunk_steps,
                progress=lambda done, total: lease.renew(),
            )
        written = _write_or_keep(store, key, ds, lease)
        if isinstance(written, str):
            return {"computed": True, "write_error": written, "worker": _worker_address()}
    finally:
        lease.release()
    summary = {**written["summary"], "computed": True, "worker": _worker_address()}
    return {**summary, "rewritten": True} if rewritten else summary


def _verified(store: RunStore, key: str, *, summary: bool) -> bool:
    """The run's digests match (and, with ``summary``, so does its recomputed summary)."""
    return verify_run_summary(store, key) if summary else store.verify_run(key)


def _write_or_keep(store: RunStore, key: str, ds: Any, lease: Any) -> dict[str, Any] | str:
    """The run's marker, or the last write error (the run then kept in :data:`_UNWRITTEN`)."""
    summary = run_summary(key, ds)
    for wait in WRITE_RETRY_S:
        try:
            return store.write_run(key, ds, summary)
        except StoreError:
            lease.renew()
            time.sleep(wait)
    try:
        return store.write_run(key, ds, summary)
    except StoreError as exc:
        if len(_UNWRITTEN) < UNWRITTEN_MAX:
            _UNWRITTEN[key] = ds
        attempts = len(WRITE_RETRY_S) + 1
        return redact(f"{exc} ({attempts} attempts; the simulated run is kept in memory)")


def _worker_address() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return ""


def _avalanches(summary: Mapping[str, Any]) -> int:
    return int(sum(summary.get("n_avalanches", [])))


def _progress(total: int, initial: int, name: str, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        desc=name,
        unit="run",
        disable=not enabled,
        file=sys.stderr,
        dynamic_ncols=True,
        smoothing=0.1,
    )


def run_sweep(
    cfg: SweepConfig,
    client: Client,
    *,
    tracker: SweepTracker | None = None,
    progress: bool = True,
    echo: Callable[[str], None] | None = None,
    verify: bool = False,
) -> SweepReport:
    """Compute every missing run of a sweep on ``client``'s cluster.

    Parameters
    ----------
    cfg
        The validated sweep.
    client
        A :class:`distributed.Client` (see :func:`cascadesweep.sweep.cluster.open_client`).
    tracker
        The MLflow writer (default: one for ``cfg``; disabled when
        ``cfg.tracking.enabled`` is false).
    progress
        Show a progress bar on stderr.
    echo
        Where one-line notes go (stderr by default).
    verify
        Check every stored run's checksums first; corrupted runs are dropped
        and recomputed (groups without a valid marker always are).

    Returns
    -------
    SweepReport

    Raises
    ------
    SweepInterrupted
        On Ctrl-C, after cancelling pending tasks (the report is attached as
        ``exc.report``).
    SweepFailed
        When runs still fail after their retries (the others are stored).
    """
    from distributed import as_completed

    say = echo or (lambda msg: print(msg, file=sys.stderr, flush=True))
    t0 = time.perf_counter()
    store = _open_store(cfg, say)
    tracking = BackgroundTracker(tracker if tracker is not None else SweepTracker(cfg, echo=say))
    summaries = _checked_summaries(store, verify, say)
    specs = plan_runs(cfg, summaries)
    report = SweepReport(name=cfg.name)
    report.already_done = sum(1 for s in specs if s.key in summaries)
    tracking.begin(specs, summaries)
    missing = [s for s in specs if s.key not in summaries]
    say(
        f"sweep {cfg.name}: {len(specs)} runs planned, {report.already_done} already in "
        f"{redact(cfg.store)}, submitting {len(missing)}"
    )
    bar = _progress(len(specs), report.already_done, cfg.name, progress)
    report.avalanches = sum(_avalanches(summaries[s.key]) for s in specs if s.key in summaries)
    bar.set_postfix(avalanches=report.avalanches)
    run = _Submission(cfg, client, store, summaries, report, tracking, bar, say)
    run.by_key.update({s.key: s for s in specs})
    ac = as_completed(run.submit(missing))
    try:
        for fut in ac:
            spec = run.collect(fut)
            if run.group_pending[spec.group] == 0:
                for f in run.top_up(spec):
                    ac.add(f)
    except KeyboardInterrupt:
        raise run.interrupted(t0) from None
    bar.close()
    _finish(run, t0)
    if not report.failed:
        remove_empty_work_dirs(store)
    if report.failed:
        lines = "\n  ".join(f"{k}: {v}" for k, v in sorted(report.failed.items()))
        raise SweepFailed(
            f"{len(report.failed)} runs failed after {cfg.retries} retries (the other "
            f"{report.done} are stored; re-submit to retry):\n  {lines}",
            report,
        )
    return report


def _open_store(cfg: SweepConfig, say: Callable[[str], None]) -> RunStore:
    """The sweep's store, created, with what killed writers left removed."""
    store = RunStore(cfg.store, cfg.store_options)
    store.ensure(sweep=cfg.name)
    cleaned = store.clean_temporaries(older_than_s=STALE_TEMPORARY_S)
    if cleaned:
        say(f"removed {cleaned} temporaries and stale leases left by killed writers")
    return store


def _checked_summaries(
    store: RunStore, verify: bool, say: Callable[[str], None]
) -> dict[str, dict[str, Any]]:
    """The summaries of the stored runs, after dropping those that fail their checks.

    Local stores are always checked (it costs a read of the store); a run whose
    files do not match its marker is repaired by recomputing it. With ``verify``
    the summaries are recomputed from the data too.
    """
    summaries = store.summaries()
    if verify or store.local:
        bad = sorted(k for k in summaries if not _verified(store, k, summary=verify))
        for key in bad:
            store.invalidate(key)
            del summaries[key]
        if bad:
            say(f"{len(bad)} stored runs failed their checksums and will be recomputed")
    return summaries


@dataclass
class _Submission:
    """The state of one submission while its tasks complete: futures, summaries, the report."""

    cfg: SweepConfig
    client: Client
    store: RunStore
    summaries: dict[str, dict[str, Any]]
    report: SweepReport
    tracking: BackgroundTracker
    bar: Any
    say: Callable[[str], None]
    by_key: dict[str, RunSpec] = field(default_factory=dict)
    group_pending: dict[str, int] = field(default_factory=dict)
    futures: dict[Any, RunSpec] = field(default_factory=dict)

    def submit(self, new: list[RunSpec]) -> list[Any]:
        """Submit the runs ``new`` to the cluster; their futures."""
        cfg, out = self.cfg, []
        for spec in new:
            fut = self.client.submit(
                execute_run,
                spec.params,
                spec.key,
                cfg.store,
                cfg.chunk_steps,
                cfg.store_options or None,
                key=TASK_PREFIX + spec.key,
                retries=cfg.retries,
                pure=False,
            )
            self.futures[fut] = spec
            self.by_key[spec.key] = spec
            self.group_pending[spec.group] = self.group_pending.get(spec.group, 0) + 1
            out.append(fut)
        return out

    def collect(self, fut: Any) -> RunSpec:
        """Record the outcome of a completed task in the report; its run's spec."""
        spec = self.futures.pop(fut)
        self.group_pending[spec.group] -= 1
        report = self.report
        try:
            result = fut.result()
        except Exception as exc:  # retries exhausted (or the worker kept dying)
            report.failed[spec.key] = f"{type(exc).__name__}: {exc}"
            self.say(f"run {spec.key} ({spec.group}, seed {spec.seed}) failed: {exc}")
        else:
            self._record(spec, result)
            self.bar.set_postfix(avalanches=report.avalanches)
        return spec

    def _record(self, spec: RunSpec, result: dict[str, Any]) -> None:
        """A task that returned: a stored run, or one its worker could not store or share."""
        report, cfg = self.report, self.cfg
        computed = result.pop("computed", True)
        worker = str(result.pop("worker", ""))
        result.pop("rewritten", None)
        if "write_error" in result:  # simulated, not stored: one line, no traceback
            report.failed[spec.key] = str(result["write_error"])
            self.say(
                f"run {spec.key} ({spec.group}, seed {spec.seed}) is not stored: "
                f"{result['write_error']}"
            )
        elif self.store.read_marker(spec.key) is None:
            # The worker says stored, the client's store does not have it: they do
            # not share the store (e.g. memory://, or a path only a worker sees).
            report.failed[spec.key] = (
                f"the worker {worker or '?'} stored run {spec.key} but this client "
                f"cannot see it in {redact(cfg.store)}: the workers do not share the store"
            )
            self.say(f"run {spec.key} ({spec.group}, seed {spec.seed}) is not in the store")
        else:
            (report.computed if computed else report.reused).append(spec.key)
            if computed:
                report.tasks[spec.key] = (worker, float(result.get("kernel_seconds", 0.0)))
            self.summaries[spec.key] = result
            report.avalanches += _avalanches(result)
            report.kernel_seconds += float(result.get("kernel_seconds", 0.0))
            self.bar.update(1)

    def top_up(self, spec: RunSpec) -> list[Any]:
        """Once a group's tasks are all done: submit the runs it still needs, or log its cells."""
        cfg, summaries = self.cfg, self.summaries
        L, eta = spec.cell["L"], spec.cell["eta"]
        group = plan_group(cfg, L, eta, summaries, spec.cell["variant"])
        inflight = {f_spec.key for f_spec in self.futures.values()}
        extra = [
            s
            for s in group
            if s.key not in summaries and s.key not in self.report.failed and s.key not in inflight
        ]
        if not extra:
            self.tracking.log_cells(summarize_cells(cfg, group, summaries))
            return []
        self.bar.total += len(extra)
        self.bar.refresh()
        return self.submit(extra)

    def interrupted(self, t0: float) -> SweepInterrupted:
        """Cancel what is pending, close the records; the error to raise (report attached)."""
        report, tracking, cfg = self.report, self.tracking, self.cfg
        report.interrupted = True
        report.planned_keys = set(self.by_key)
        self.client.cancel(list(self.futures), force=True)
        self.bar.close()
        stored, planned = count_stored(cfg, report.planned_keys), len(self.by_key)
        tracking.log_sweep_metrics(
            {"runs_done": stored, "runs_planned": planned, "runs_computed": len(report.computed)},
            step=stored,
        )
        tracking.finish("KILLED")
        tracking.close(timeout=15)
        report.tracking_error = tracking.error
        report.wall_seconds = time.perf_counter() - t0
        return SweepInterrupted(
            f"interrupted: {stored} of {planned} runs are stored in {redact(cfg.store)}; "
            "submit the same file again to resume",
            report,
        )


def _finish(run: _Submission, t0: float) -> None:
    """Plan again with every result in, sync MLflow and close the sweep's records."""
    cfg, summaries, report, tracking = run.cfg, run.summaries, run.report, run.tracking
    final = plan_runs(cfg, summaries)
    report.planned = len(final)
    tracking.sync(final, summaries)
    runs_done = sum(1 for s in final if s.key in summaries)
    tracking.log_sweep_metrics(  # step = runs done, as everywhere: the latest value is the last
        {
            "runs_done": runs_done,
            "runs_planned": len(final),
            "runs_computed": len(report.computed),
            "avalanches": sum(_avalanches(summaries[s.key]) for s in final if s.key in summaries),
            "wall_seconds": time.perf_counter() - t0,
            "kernel_seconds_computed": report.kernel_seconds,
        },
        step=runs_done,
    )
    tracking.finish("FAILED" if report.failed else "FINISHED")
    tracking.close()
    report.tracking_error = tracking.error
    report.planned_keys = {s.key for s in final}
    report.wall_seconds = time.perf_counter() - t0


def remove_empty_work_dirs(store: RunStore) -> None:
    """Remove a local store's ``.tmp/leases``, ``.tmp/writes`` and ``.tmp`` when they are empty.

    The leases go first: a lease held by another client (a run being computed
    now) keeps them all. A later write or claim creates them again.
    """
    if not store.local:
        return
    local = store.local_backend
    for folder in (local.leases_dir, local.writes_dir, local.work_dir):
        try:
            folder.rmdir()  # only ever an empty folder
        except FileNotFoundError:
            continue
        except OSError:
            return


def process_seconds() -> float:
    """Seconds since this process started: a command's true wall time, start-up included."""
    import psutil

    return time.time() - psutil.Process().create_time()


def load_submission(
    path: str,
    scale: str | None = None,
    *,
    force: bool = False,
    sets: Sequence[str] = (),
    **overrides: Any,
) -> SweepConfig:
    """Load a sweep file with command-line ``overrides`` and run the submit pre-flight.

    ``sets`` are ``KEY=VALUE`` overrides of the file's fields
    (:mod:`cascadesweep.sweep.overrides`), ``overrides`` those of the named options.

    Raises
    ------
    InputError
        Every problem of the file, then every problem the pre-flight finds
        (:func:`cascadesweep.sweep.preflight.check_submit_ready`: the store, the
        tracking database, the cluster); nothing is written or submitted.
    """
    from cascadesweep.sweep.config import load_sweep
    from cascadesweep.sweep.preflight import check_submit_ready

    cfg = load_sweep(path, scale, force=force, sets=sets).with_overrides(**overrides)
    check_submit_ready(cfg, force=force)
    return cfg


def submit_sweep(
    cfg: SweepConfig,
    *,
    progress: bool = True,
    verify: bool = False,
    echo: Callable[[str], None] | None = None,
) -> SweepReport:
    """Open the sweep's cluster, run it (:func:`run_sweep`), close the cluster; Ctrl-C-safe.

    The whole submission runs under :func:`interrupt_guard`. The runs stored
    are counted from the store once the cluster is closed (``report.stored``),
    also when interrupted.

    Raises
    ------
    SweepInterrupted
        On Ctrl-C, its message giving that count.
    """
    from cascadesweep.sweep.cluster import open_client

    say = echo or (lambda msg: print(msg, file=sys.stderr, flush=True))
    with interrupt_guard(say) as received:
        try:
            with open_client(cfg, echo=say) as client:
                report = run_sweep(cfg, client, progress=progress, verify=verify, echo=say)
        except SweepInterrupted as exc:
            report = exc.report
        except KeyboardInterrupt:  # before the sweep's loop started, or after it ended
            report = SweepReport(name=cfg.name, interrupted=True)
    keys = report.planned_keys or None
    report.stored = count_stored(cfg, keys)
    if report.interrupted:
        report.signum = received[0] if received else int(signal.SIGINT)
        store = RunStore(cfg.store, cfg.store_options)
        if store.exists():  # leases of the workers the cluster's closing killed
            store.clean_temporaries(older_than_s=STALE_TEMPORARY_S)
        by = "" if report.signum == signal.SIGINT else f" by {signal.Signals(report.signum).name}"
        of = f" of {len(report.planned_keys)}" if report.planned_keys else ""
        raise SweepInterrupted(
            f"interrupted{by} after {process_seconds():.1f} s: {report.stored}{of} runs are "
            f"stored in {redact(cfg.store)}; submit the same file again to resume",
            report,
        )
    return report


def count_stored(cfg: SweepConfig, keys: set[str] | None = None) -> int:
    """Runs of the sweep that the store holds complete (its markers, not the client's tally).

    ``keys`` restricts the count to those run keys (default: the sweep's plan).
    """
    store = RunStore(cfg.store, cfg.store_options)
    if not store.exists():
        return 0
    complete = store.complete_keys()
    if keys is None:
        keys = {s.key for s in plan_runs(cfg, store.summaries())}
    return len(complete & keys)


@contextlib.contextmanager
def interrupt_guard(echo: Callable[[str], None] | None = None) -> Iterator[list[int]]:
    """First Ctrl-C or SIGTERM: ``KeyboardInterrupt``; further ones while stopping: a note.

    Wrap the whole submission (the sweep and the cluster's closing) so a
    second signal cannot cut the clean-up short and leave workers behind.
    SIGTERM (``kill PID``, a batch system's time limit) is handled as Ctrl-C
    is. Yields a list that receives the first signal's number. Outside the
    main thread this does nothing.

    A signal that lands while a finalizer (``__del__``) runs, say a Dask
    future's, is delivered again once it has returned
    (:func:`cascadesweep.sweep.interrupts.deferred_from_finalizer`): raised
    there, the interrupt would be dropped and the sweep go on to its end.
    """
    received: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield received
        return
    say = echo or (lambda msg: print(msg, file=sys.stderr, flush=True))
    stopping = False

    def handler(signum: int, frame: Any) -> None:
        nonlocal stopping
        if not stopping and deferred_from_finalizer(signum, frame):
            return
        if stopping:
            say(
                "already stopping: cancelling the tasks and closing the cluster (a few "
                "seconds); the store stays consistent and the same submit resumes"
            )
            return
        stopping = True
        received.append(signum)
        raise KeyboardInterrupt

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield received
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def track_sweep(cfg: SweepConfig, echo: Callable[[str], None] | None = None) -> SweepTracker:
    """Bring MLflow up to date from the store (``cascadesweep sync``); returns the tracker.

    Raises
    ------
    CascadesweepError
        When the tracking URI cannot be reached.
    """
    store = RunStore(cfg.store, cfg.store_options)
    tracker = SweepTracker(cfg, echo=echo, enabled=True)
    summaries = store.summaries()
    specs = plan_runs(cfg, summaries)
    if not tracker.start(counts=store_counts(specs, summaries), hold=False):
        raise CascadesweepError(f"cannot bring tracking up to date: {tracker.error}")
    if tracker.held_by is not None:
        tracker.echo(
            f"the sweep's parent run is held by a running client ({tracker.held_by}); "
            "its status is left to that client"
        )
    tracker.sync(specs, summaries)
    done = sum(1 for s in specs if s.key in summaries)
    tracker.log_sweep_metrics(
        {
            "runs_done": done,
            "runs_planned": len(specs),
            "avalanches": sum(_avalanches(summaries[s.key]) for s in specs if s.key in summaries),
        },
        step=done,
    )
    tracker.finish("FINISHED" if done == len(specs) else "KILLED")
    if tracker.error:
        raise CascadesweepError(f"tracking update failed: {tracker.error}")
    return tracker
