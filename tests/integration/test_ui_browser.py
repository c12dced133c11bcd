"""`cascadesweep ui` in a real browser: the printed address lands on the sweep's runs table.

A store of synthetic catalogues is aggregated and synced into MLflow (SQLite),
`cascadesweep ui` serves it on 127.0.0.1, and headless Chromium (Debian's
``chromium``, installed by ``.ci/run``) renders the printed URL. The rendered page
must show a cell run's name and an exponent from the exponents table, with the
columns of its statistical (``_err``) and systematic (``_sys``) errors, not the
GenAI onboarding page. The address is printed only once the server answers.
Every process started here is stopped by its PID.
"""

from __future__ import annotations

import contextlib
import html
import json
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path

import psutil
import pytest
from sweep_helpers import BIN, cli, free_port, stop, wait_for_http
from synthetic_sweep import write_synthetic_sweep

pytestmark = [pytest.mark.integration, pytest.mark.browser]

CELL_RUN = "L8 η0.2 c2.5"  # short run names (cascadesweep.sweep.tracking.short_run_name)
AGGREGATE_KEY = ("eta=0.2", "c2.5")


def _chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    pytest.skip("no headless Chromium: install Debian's `chromium` (.ci/run does)")


def _visible_text(dom: str) -> str:
    """The text a reader sees: tags, scripts and styles (and SVG path data) removed."""
    dom = re.sub(r"(?is)<(script|style|svg)\b.*?</\1>", " ", dom)
    return html.unescape(re.sub(r"<[^>]+>", "\n", dom))


def _render(browser: str, url: str, profile: Path, budget_ms: int = 20000) -> str:
    cmd = [
        browser, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
        "--disable-dev-shm-usage", f"--user-data-dir={profile}", "--window-size=1920,1200",
        f"--virtual-time-budget={budget_ms}", "--dump-dom", url,
    ]  # fmt: skip
    out_file = profile.parent / "dom.html"
    with out_file.open("w") as fh:
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.DEVNULL)
    seen: dict[int, psutil.Process] = {}  # the browser's helper processes, to stop by PID
    deadline = time.monotonic() + 120
    try:
        while proc.poll() is None and time.monotonic() < deadline:
            with contextlib.suppress(psutil.NoSuchProcess):
                seen.update({p.pid: p for p in psutil.Process(proc.pid).children(recursive=True)})
            time.sleep(0.2)
    finally:
        stop(proc, sig_kill=True)
        for p in seen.values():
            with contextlib.suppress(psutil.NoSuchProcess):
                if p.is_running():  # psutil tells a reused PID apart
                    p.kill()
    return out_file.read_text(errors="replace")


def test_printed_url_shows_the_runs_table_in_chromium(tmp_path: Path) -> None:
    browser = _chromium()
    sweep = write_synthetic_sweep(tmp_path)
    res = cli("aggregate", str(sweep), "--n-boot", "10", "--collapse-boot", "0")
    assert res.returncode == 0, res.stderr
    res = cli("sync", str(sweep))  # the cell runs, from the store
    assert res.returncode == 0, res.stderr
    doc = json.loads(next((tmp_path / "data").glob("*_exponents_all.json")).read_text())
    row = next(r for r in doc["rows"] if (f"eta={r['eta']:g}", r["rule"]) == AGGREGATE_KEY)
    tau_s = f"{row['tau_s']:.4f}"[:-1]  # the UI shows the metric in full; compare 3 decimals

    port = free_port()
    ui = subprocess.Popen(
        [str(BIN / "cascadesweep"), "ui", str(sweep), "--port", str(port)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    try:
        assert ui.stdout is not None
        line = ui.stdout.readline()
        found = re.search(r"(http://127\.0\.0\.1:\d+/\S+)", line)
        assert found, line
        url = found.group(1)
        assert "workflowType=machine_learning" in url and "/runs" in url, url
        wait_for_http(f"http://127.0.0.1:{port}/health", ui, timeout=180)
        text = dom = ""
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:
            dom = _render(browser, url, tmp_path / "profile")
            text = _visible_text(dom)
            if CELL_RUN in text and tau_s in text:
                break
        assert "Send your first trace" not in text
        assert CELL_RUN in text, text[-3000:]
        assert tau_s in text, (tau_s, text[-3000:])
        assert "η0.2 c2.5 all" in text  # the aggregate run, its rule and selection readable
        # the saved view's error columns: the table renders the columns within the window
        # (ag-grid virtualises the others), so the first exponent's statistical and
        # systematic errors, by their column ids
        for column in ("D", "D_err", "D_sys"):
            assert f'col-id="metrics.`{column}`"' in dom, column
    finally:
        if ui.poll() is None:
            ui.send_signal(signal.SIGTERM)  # `ui` stops its MLflow server and workers
            try:
                ui.communicate(timeout=60)
            except subprocess.TimeoutExpired:
                stop(ui, sig_kill=True)
    assert ui.returncode == 128 + signal.SIGTERM
