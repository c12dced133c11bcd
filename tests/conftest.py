"""Shared fixtures, and the test tiers (tests/fixtures/tiers.py, docs/testing.md)."""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path

import numpy as np
import pytest

_FIXTURES = str(Path(__file__).resolve().parent / "fixtures")
if _FIXTURES not in sys.path:  # helper modules of tests/fixtures/ import by their plain names
    sys.path.insert(0, _FIXTURES)

from dask_idle import quiet_dask_timers  # noqa: E402
from numba_warmup import configure_numba_cache, warm_numba  # noqa: E402
from scheduling import file_rank, longest_first  # noqa: E402
from tiers import TIERS, resolve_tier  # noqa: E402

TESTS = Path(__file__).resolve().parent

#: Every test collected in this process (before ``-m`` deselects any) and its tiers.
TIERS_SEEN = pytest.StashKey[dict[str, tuple[str, ...]]]()

#: Dask's ``scheduler`` setting when the current test module started, and the modules that
#: left it changed (a distributed ``Client`` that failed to start or was never closed leaves
#: ``scheduler: dask.distributed`` behind, and every later in-process computation of the same
#: test process then fails with "no Client active").
_DASK_SCHEDULER: dict[str, object] = {}
DASK_LEAKS: list[str] = []


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--all",
        action="store_true",
        dest="all_tiers",
        help="run every tier (default, integration, distributed, slow, quality), as CI does; "
        "without it `pytest` runs the default tier (docs/testing.md)",
    )


def pytest_configure(config: pytest.Config) -> None:
    if config.getoption("all_tiers"):
        config.option.markexpr = ""  # addopts' `-m default` no longer selects
    configure_numba_cache(config)
    quiet_dask_timers()


@pytest.hookimpl(tryfirst=True)  # before pytest-xdist's controller starts its workers
def pytest_sessionstart(session: pytest.Session) -> None:
    warm_numba(session.config)


@pytest.hookimpl(tryfirst=True)  # before `-m` deselects: every collected test gets its tier
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Give each test exactly its tier's marker; record every test's tiers for test_tiers.py.

    The tier markers a test inherits are replaced by the one it resolves to, so that
    ``-m integration`` does not select a distributed test marked ``integration`` as well.
    The tests are then ordered longest file first (tests/fixtures/scheduling.py).
    """
    seen: dict[str, tuple[str, ...]] = {}
    for item in items:
        try:
            parts = item.path.resolve().relative_to(TESTS).parts
        except ValueError:
            parts = ()
        seen[item.nodeid] = resolve_tier(parts, (m.name for m in item.iter_markers()))
    for item in items:
        for node in item.listchain():
            node.own_markers[:] = [m for m in node.own_markers if m.name not in TIERS]
    for item in items:
        for tier in seen[item.nodeid]:
            item.add_marker(tier)
            item.user_properties.append(("tier", tier))  # in --junitxml reports
    config.stash[TIERS_SEEN] = seen

    def rank(item: pytest.Item) -> tuple[int, int]:
        try:
            path = item.path.resolve().relative_to(TESTS).as_posix()
        except ValueError:
            path = item.nodeid.split("::", 1)[0]
        tiers = seen[item.nodeid]
        return file_rank(path, tiers[0] if len(tiers) == 1 else None)

    items[:] = longest_first(items, rank)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_teardown(item: pytest.Item, nextitem: pytest.Item | None):
    """Each test module leaves Dask's global ``scheduler`` setting as it found it, and no
    distributed ``Client`` open.

    Checked where the module's fixtures have been torn down (the teardown of its last test),
    so a module's client may be the default for all of its tests. A module that leaves the
    setting changed gets it restored, and is named at the end of the run.
    """
    yield
    module = item.nodeid.split("::")[0]
    if nextitem is not None and nextitem.nodeid.split("::")[0] == module:
        return
    dask = sys.modules.get("dask")
    before = _DASK_SCHEDULER.get(module)
    now = None if dask is None else dask.config.get("scheduler", None)
    if now != before:
        item.user_properties.append(("dask_leak", f"{module}: scheduler {before!r} -> {now!r}"))
        if before is None:
            dask.config.config.pop("scheduler", None)
        else:
            dask.config.set(scheduler=before)
    # Dask computes on any Client still open in the process, whatever the setting says
    # (dask.base.get_scheduler asks distributed.get_client): none may outlive its module.
    clients = sys.modules.get("distributed.client")
    for client in [] if clients is None else list(clients._global_clients.values()):
        if client.status in ("closed", "closing"):
            continue
        item.user_properties.append(("dask_leak", f"{module}: a distributed Client left open"))
        with contextlib.suppress(Exception):
            client.close(timeout=5)


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    module = item.nodeid.split("::")[0]
    if module not in _DASK_SCHEDULER:
        dask = sys.modules.get("dask")
        _DASK_SCHEDULER[module] = None if dask is None else dask.config.get("scheduler", None)


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    DASK_LEAKS.extend(value for name, value in report.user_properties if name == "dask_leak")


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """Name the test modules whose Dask setting had to be restored or Client closed."""
    for line in DASK_LEAKS:
        terminalreporter.write_line(f"dask state restored after {line}")


@pytest.fixture(scope="session")
def collected_tiers(request: pytest.FixtureRequest) -> dict[str, tuple[str, ...]]:
    """Every test collected in this process and its tiers (see pytest_collection_modifyitems)."""
    return request.config.stash[TIERS_SEEN]


REPO = Path(__file__).resolve().parents[1]
TREX_LOCUSTS = (REPO / ".." / "shared" / "data" / "trex-locusts-15").resolve()


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded NumPy generator: tests that draw random data are reproducible."""
    return np.random.default_rng(20240611)


@pytest.fixture
def tracks_rng() -> np.random.Generator:
    """The seeded generator of the tracked-data tests (the seed they were written with)."""
    return np.random.default_rng(20240517)


@pytest.fixture(scope="session")
def trex_locusts() -> Path:
    """The shared TRex export (15 locusts); skipped where the shared folder is absent."""
    if not TREX_LOCUSTS.is_dir() or not list(TREX_LOCUSTS.glob("*.npz")):
        pytest.skip(f"shared TRex data not found at {TREX_LOCUSTS} (needs <repo>/../shared/data)")
    return TREX_LOCUSTS


@pytest.fixture(scope="session")
def trajectorytools_data() -> Path:
    """The example trajectories bundled with trajectorytools (optional test dependency)."""
    tt = pytest.importorskip("trajectorytools", reason="trajectorytools (test extra) not installed")
    data = Path(tt.__file__).resolve().parent / "data"
    if not (data / "test_trajectories_idtrackerai.npy").exists():
        pytest.skip(f"trajectorytools has no bundled data in {data}")
    return data
