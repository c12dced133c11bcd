"""What a user's terminal shows, captured in a pseudo-terminal: `ui` prints its address only once
the server answers, keeps the server's access log and warnings in a log file, and refuses a taken
port by name; `submit` and `report` show their lines and bars and no stray log lines or warnings.
"""

from __future__ import annotations

import contextlib
import re
import subprocess
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from pty_helpers import start_in_pty, stray_lines
from sweep_helpers import BIN, free_port, write_sweep

pytestmark = pytest.mark.integration

CLI = str(BIN / "cascadesweep")


def _answers(url: str) -> bool:
    try:
        with urllib.request.urlopen(url, timeout=5) as resp:
            return resp.status == 200
    except OSError:
        return False


def test_ui_prints_the_url_once_the_server_answers_and_refuses_a_taken_port(tmp_path: Path):
    path = write_sweep(tmp_path, name="ui")
    port = free_port()
    ui = start_in_pty([CLI, "ui", str(path), "--port", str(port)])
    try:
        assert ui.wait_for(lambda t: "runs of ui:" in t, timeout=300), ui.text
        # the address is printed only now: the server must answer at once
        assert _answers(f"http://127.0.0.1:{port}/health"), ui.text
        lines = ui.lines()
        log = tmp_path / "data" / "mlflow-ui.log"
        assert lines[0] == (
            f"starting the MLflow UI on 127.0.0.1:{port} (server log: {log}) ..."
        ), lines
        assert re.fullmatch(r"MLflow UI ready after \d+ s \(Ctrl-C stops it\)", lines[-2]), lines
        assert lines[-1].startswith(f"runs of ui: http://127.0.0.1:{port}/#/experiments"), lines
        assert all(ln.startswith("  still starting (") for ln in lines[1:-2]), lines

        # the server runs without MLflow's job execution (no job runner under it)
        import psutil

        tree = psutil.Process(ui.proc.pid).children(recursive=True)
        assert tree and all(
            p.environ().get("MLFLOW_SERVER_ENABLE_JOB_EXECUTION") == "false" for p in tree
        )
        assert not any("job" in " ".join(p.cmdline()).lower() for p in tree), [
            p.cmdline() for p in tree
        ]

        # a second `ui` on the same port: named, --port suggested, exit 2, before any start
        t0 = time.monotonic()
        again = start_in_pty([CLI, "ui", str(path), "--port", str(port)])
        code = again.finish(timeout=120)
        assert code == 2, again.text
        (message,) = again.lines()
        assert message.startswith(f"error: --port {port}: 127.0.0.1:{port} is already in use")
        assert re.search(r"choose another with --port \d+$", message), message
        assert "starting the MLflow UI" not in again.text
        assert time.monotonic() - t0 < 60  # no server started and waited for

        # page views: the access log goes to the log file, nothing to the terminal
        before = len(ui.lines())
        pages = ("/", "/health", "/ajax-api/2.0/mlflow/experiments/search?max_results=5")
        for page in pages:
            with contextlib.suppress(urllib.error.HTTPError):  # an error page is logged too
                urllib.request.urlopen(f"http://127.0.0.1:{port}{page}", timeout=30).read()
        time.sleep(2)
        ui.drain()
        assert len(ui.lines()) == before, ui.lines()[before:]
        assert "GET /health" in log.read_text()  # the access log, where the printed path says
        assert not stray_lines(ui.lines()), ui.lines()
    finally:
        code = ui.stop()
    assert code == 143, ui.text  # 128 + SIGTERM: the server was stopped with it
    assert not stray_lines(ui.lines()), ui.lines()
    assert _answers(f"http://127.0.0.1:{port}/health") is False


def test_submit_and_report_show_no_stray_log_lines_or_warnings(tmp_path: Path):
    path = write_sweep(tmp_path, name="console", grid={"L": [8, 12], "eta": [0.2], "seeds": 3})
    submit = start_in_pty([CLI, "submit", str(path), "--workers", "2"])
    assert submit.finish(timeout=600) == 0, submit.text
    lines = submit.lines()
    assert any(re.match(r"sweep console: 6/6 runs stored \(6 computed now\)", ln) for ln in lines)
    assert any(ln.startswith("console: 100%") for ln in lines), lines  # the progress bar
    assert not stray_lines(lines), lines

    out = tmp_path / "report"
    report = start_in_pty(
        [CLI, "report", str(path), "--out", str(out), "--n-boot", "4", "--collapse-boot", "0"]
    )
    assert report.finish(timeout=600) == 0, report.text
    lines = report.lines()
    assert lines[-1].startswith(f"{out}/summary.md: "), lines
    assert not stray_lines(lines), lines
    summary = (out / "summary.md").read_text()
    assert "What these sizes can show" in summary and "docs/results.md" in summary
    assert _bar("run statistics", report.text), report.text  # a bar with an ETA, then gone

    # export, import, aggregate: a bar each on a terminal, none when stderr is not one
    zip_path = tmp_path / "console.zip"
    export = start_in_pty([CLI, "export", str(path), "--out", str(zip_path)])
    assert export.finish(timeout=300) == 0, export.text
    assert _bar("export", export.text) and not stray_lines(export.lines()), export.text
    other = tmp_path / "other" / "console.zarr"
    imp = start_in_pty([CLI, "import", str(zip_path), str(path), "--set", f"store={other}"])
    assert imp.finish(timeout=300) == 0, imp.text
    assert _bar("import", imp.text) and not stray_lines(imp.lines()), imp.text
    assert "imported 6 runs into" in imp.text
    agg = start_in_pty([CLI, "aggregate", str(path), "--n-boot", "4", "--collapse-boot", "0"])
    assert agg.finish(timeout=600) == 0, agg.text
    assert _bar("run statistics", agg.text) and _bar("cells", agg.text), agg.text
    assert not stray_lines(agg.lines()), agg.lines()
    piped = subprocess.run(
        [CLI, "export", str(path), "--out", str(tmp_path / "piped.zip")],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert piped.returncode == 0 and piped.stderr == "", piped.stderr  # no bar into a file


def _bar(desc: str, text: str) -> bool:
    """A tqdm bar named ``desc`` with its elapsed and remaining time (``[00:01<00:02, ...]``;
    ``<?`` before the first step, all that a fast command may show)."""
    pattern = rf"{re.escape(desc)}[^:\r\n]*: +\d+%\|.*?\| *\d+/\d+ \[\d+:\d+<(\d+:\d+|\?)"
    return re.search(pattern, text) is not None


def test_tracks_analyse_shows_its_stages_with_an_eta(tmp_path: Path):
    rng = np.random.default_rng(20240517)
    steps = rng.normal(0, 0.3, (3000, 8, 2)).cumsum(axis=0)  # 8 random walkers
    np.save(tmp_path / "walk.npy", steps)
    args = [CLI, "tracks", "analyse", str(tmp_path / "walk.npy"), "--out", str(tmp_path / "o")]
    args += ["--no-track", "--no-figures", "--thresholds", "0.5:1.5:4", "--min-avalanches", "10"]
    run = start_in_pty([*args, "--n-boot", "2"])
    code = run.finish(timeout=600)
    assert code == 0, run.text
    assert _bar("tracks", run.text), run.text
    assert re.search(r"tracks: +\d+%.*\d/4 \[", run.text), run.text
    assert not any("Traceback" in ln for ln in run.lines())
