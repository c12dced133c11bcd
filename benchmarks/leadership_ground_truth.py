"""Ground truth for the leadership measure: the tracked-data pipeline on model trajectories.

The paper infers effective leaders of fish schools from the leadership
probability chi_i against a null model of independent turning. Here the
answer is known: model schools (N = 16, 100, 400 at density 1; eta = 0.1,
0.2, 0.3) are recorded as trajectories (:func:`cascadesweep.recording.record_trajectories`,
written as movement netCDF and read back with format detection, as
``cascadesweep tracks analyse`` reads them) and analysed by the tracked-data
pipeline (:func:`cascadesweep.jobs.track_pipeline.analyse_tracks`: Savitzky-Golay
smoothing 7/3, the velocity stencil of Eq. 1, the turning angles of Eq. 2, a
threshold scan, avalanches, chi_i with its exact Poisson-binomial null; the
paper's null form through :func:`cascadesweep.analysis.leadership.analyse_leadership`,
the function the pipeline calls with ``null_form``).

An individual is *flagged as a leader* when, at false discovery rate q = 0.1
(Benjamini-Hochberg over every threshold and individual of the recording),
its chi_i lies above the null (one-sided p-values, ``p_value_high``). Its
*q-value* is the smallest q that flags it (the minimum over thresholds of the
BH-adjusted p-values); the ROC-style figure sweeps the cut on it.

Variants: perturbed leader (the ground truth: individual_0 turns by Delta ~
U[-pi, pi] every 250 steps and never by the follower rule), fixed leader
(individual_0 never turns at all), switching leader (the role passes at each
perturbation; the trajectories name the leader per frame) and the standard
model (no leader: every flag is false). The leader is an individual like any
other for the pipeline: it is an *initiator* of an avalanche when its own
turning angle, computed from its recorded trajectory, exceeds the threshold in
the avalanche's first frame.

Conditions at eta = 0.2 besides the clean 10^4-frame recording: Gaussian
tracking noise on every coordinate (sigma = 0.05 v0), every second frame only
(frame subsampling), and the first 2500 frames only (recording length).

Run (2 worker processes; wall time and CPU in the output):
    .venv/bin/python benchmarks/leadership_ground_truth.py --jobs 2 \
        --out out/leadership_ground_truth
Writes ``runs.csv`` (one row per recording, condition and null form),
``table.md`` and ``roc.png`` into ``--out``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
import pandas as pd
import xarray as xr
from _common import cpu_model

VARIANTS = ("perturbed_leader", "switching_leader", "fixed_leader", "standard")
SIZES = (4, 10, 20)  # L: N = 16, 100, 400
ETAS = (0.1, 0.2, 0.3)
SEEDS = (1, 2, 3)
FRAMES = 10_000
WARMUP = 3_000
ROBUST_ETA = 0.2
NOISE = 0.05  # tracking noise, in units of v0 (per coordinate)
SHORT = 2_500
SUBSAMPLE = 2
FDR = 0.1
# the scan: turning angles of model trajectories (v0 per frame, smoothed) are small
THRESHOLDS = tuple(float(v) for v in np.round(np.geomspace(0.02, 0.8, 12), 4))


@dataclass(frozen=True)
class Task:
    variant: str
    L: int
    eta: float
    seed: int
    frames: int
    robust: bool


def _conditions(task: Task) -> list[tuple[str, dict]]:
    out = [("clean", {})]
    if task.robust:
        out += [
            ("noise", {"noise": NOISE}),
            ("subsample", {"subsample": SUBSAMPLE}),
            ("short", {"frames": min(SHORT, task.frames)}),
        ]
    return out


def _prepare(ds: xr.Dataset, v0: float, seed: int, noise=0.0, subsample=1, frames=None):
    """The recording as tracked data under one condition (noise, subsampling, length)."""
    from cascadesweep.io import make_trajectories

    pos = ds["position"].values
    if frames is not None:
        pos = pos[:frames]
    if subsample > 1:
        pos = pos[::subsample]
    if noise > 0:
        rng = np.random.default_rng([seed, 7919])
        pos = pos + rng.normal(0.0, noise * v0, pos.shape)
    return make_trajectories(
        pos,
        individuals=[str(n) for n in ds["individual"].values],
        space_unit=ds.attrs["space_unit"],
        source_software=ds.attrs["source_software"],
        source_file=ds.attrs["source_file"],
    )


def _leads(traj: xr.Dataset, names: list[str], frames: int) -> np.ndarray:
    """Perturbations each individual received as the leader, in the analysed window."""
    led = np.zeros(len(names), np.int64)
    if "leader" not in traj:
        return led
    lead = np.asarray(traj["leader"].values[:frames]).astype(str)
    pert = np.asarray(traj["perturbation"].values[:frames], bool)
    index = {n: i for i, n in enumerate(names)}
    for name in lead[pert]:
        led[index[name]] += 1
    return led


def _q_values(lead: xr.Dataset) -> np.ndarray:
    """Per individual: the smallest FDR that flags its chi as above the null."""
    from cascadesweep.analysis.leadership import benjamini_hochberg_adjusted

    adj = benjamini_hochberg_adjusted(lead["p_value_high"].values)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN individuals
        q = np.nanmin(adj, axis=0)
    return np.where(np.isfinite(q), q, 1.0)


def run_task(task: Task) -> list[dict]:
    warnings.simplefilter("ignore")
    from cascadesweep.analysis.leadership import analyse_leadership
    from cascadesweep.analysis.tracks import TrackSettings
    from cascadesweep.io import load_trajectories
    from cascadesweep.io.export import write_netcdf
    from cascadesweep.jobs.track_pipeline import analyse_tracks
    from cascadesweep.model import make_params
    from cascadesweep.recording import TrajectoryRecording, record_trajectories

    t0 = time.perf_counter()
    c0 = time.process_time()
    params = make_params(
        L=task.L, eta=task.eta, variant=task.variant, steps=task.frames, warmup=WARMUP,
        seed=task.seed, threshold_factors=(2.5,),
    )  # fmt: skip
    run = record_trajectories(params, TrajectoryRecording(frames=task.frames))
    with tempfile.TemporaryDirectory() as tmp:
        path = write_netcdf(run.trajectories, Path(tmp) / "school.nc")
        recorded = load_trajectories(path)  # format detection, as `tracks analyse` does
    record_s = time.process_time() - c0
    names = [str(n) for n in recorded["individual"].values]
    rows = []
    settings = TrackSettings(thresholds=THRESHOLDS, min_avalanches=10, null_form="exact")
    for cond, kw in _conditions(task):
        c1 = time.process_time()
        ds = _prepare(recorded, params.v0, task.seed, **kw)
        res = analyse_tracks(ds, settings)
        cat = res.catalogue
        sel = [np.isclose(cat["threshold"].values, t) for t in THRESHOLDS]
        paper = analyse_leadership(
            res.phi.values,
            np.asarray(THRESHOLDS),
            [cat["start"].values[s] for s in sel],
            [cat["duration"].values[s] for s in sel],
            min_duration=settings.min_duration,
            level=settings.level,
            form="paper",
        )
        frames = kw.get("frames", task.frames)
        led = _leads(run.trajectories, names, frames)
        for form, lead in (("exact", res.leadership), ("paper", paper)):
            q = _q_values(lead)
            flagged = q <= FDR
            if task.variant in ("perturbed_leader", "fixed_leader"):
                truth = np.zeros(len(names), bool)
                truth[0] = True
            elif task.variant == "switching_leader":
                truth = led > 0
            else:
                truth = np.zeros(len(names), bool)
            chi = lead["chi"].values
            excess = np.nanmax(chi - lead["chi_null_mean"].values, axis=0) if chi.size else chi
            rows.append(
                dict(
                    variant=task.variant, N=task.L * task.L, L=task.L, eta=task.eta,
                    seed=task.seed, condition=cond, form=form,
                    frames=int(ds.sizes["time"]),
                    n_long=int(lead["n_long_avalanches"].values.sum()),
                    leader_q=float(q[0]) if task.variant != "standard" else np.nan,
                    leader_flagged=bool(flagged[0]) if task.variant != "standard" else False,
                    leader_chi_excess=float(excess[0]) if np.isfinite(excess[0]) else np.nan,
                    n_flagged=int(flagged.sum()),
                    n_false=int((flagged & ~truth).sum()),
                    n_true=int(truth.sum()),
                    n_true_flagged=int((flagged & truth).sum()),
                    led_max=int(led.max()),
                    led_of_flagged=float(led[flagged].mean()) if flagged.any() else np.nan,
                    follower_q=" ".join(f"{v:.4g}" for v in q[1:]),
                    analyse_cpu_s=time.process_time() - c1,
                    record_cpu_s=record_s,
                )
            )  # fmt: skip
    for r in rows:
        r["task_wall_s"] = time.perf_counter() - t0
    return rows


def tasks(quick: bool) -> list[Task]:
    sizes, etas, seeds, frames = (SIZES[:2], (0.2,), SEEDS[:1], 4000) if quick else (
        SIZES, ETAS, SEEDS, FRAMES
    )  # fmt: skip
    out = [
        Task(v, L, eta, s, frames, robust=eta == ROBUST_ETA)
        for L in sorted(sizes, reverse=True)  # largest first: the pool ends evenly
        for eta in etas
        for v in VARIANTS
        for s in seeds
    ]
    return out


def _fmt(x: float, n: int = 2) -> str:
    return "–" if not np.isfinite(x) else f"{x:.{n}f}"


def _rows(df: pd.DataFrame, variant: str) -> list[tuple[int, float, str, pd.DataFrame]]:
    sub = df[df.variant == variant]
    out = []
    for n in sorted(sub.N.unique()):
        for eta in sorted(sub.eta.unique()):
            out.append(
                (n, eta, "clean", sub[(sub.N == n) & (sub.eta == eta) & (sub.condition == "clean")])
            )
        for cond in ("noise", "subsample", "short"):
            g = sub[(sub.N == n) & (sub.eta == ROBUST_ETA) & (sub.condition == cond)]
            if not g.empty:
                out.append((n, ROBUST_ETA, cond, g))
    return [r for r in out if not r[3].empty]


_COND = {
    "clean": "10^4 frames",
    "noise": f"+ noise {NOISE:g} v0",
    "subsample": f"every {SUBSAMPLE}nd frame",
    "short": f"{SHORT} frames",
}


def summarise(df: pd.DataFrame) -> str:
    """The markdown tables of docs/results.md (FDR q = 0.1, one-sided, BH per recording)."""
    lines = [
        "Perturbed leader (individual_0): runs in which it is flagged, and false flags "
        "(followers flagged) per run, for the exact null (r_i = q_i/Q) and the paper's "
        "(r_i = q_i); median q-value of the leader (exact).",
        "",
        "| N | η | recording | runs | leader flagged, exact | paper | false flags/run, exact "
        "| paper | leader q-value (median) |",
        "|" + "---|" * 9,
    ]
    for n, eta, cond, g in _rows(df, "perturbed_leader"):
        ex, pa = g[g.form == "exact"], g[g.form == "paper"]
        lines.append(
            f"| {n} | {eta:g} | {_COND[cond]} | {len(ex)} | {int(ex.leader_flagged.sum())}/"
            f"{len(ex)} | {int(pa.leader_flagged.sum())}/{len(pa)} | {_fmt(ex.n_false.mean())} "
            f"| {_fmt(pa.n_false.mean())} | {ex.leader_q.median():.2g} |"
        )
    lines += [
        "",
        "Controls: the fixed leader (never turns), the switching leader (leaders = the "
        "individuals that received at least one perturbation in the window) and the "
        "standard model (no leader: recordings with at least one flag).",
        "",
        "| variant | N | η | recording | runs | true leaders flagged, exact | paper "
        "| false flags/run, exact | paper |",
        "|" + "---|" * 9,
    ]
    for variant in ("fixed_leader", "switching_leader", "standard"):
        for n, eta, cond, g in _rows(df, variant):
            ex, pa = g[g.form == "exact"], g[g.form == "paper"]
            if variant == "standard":
                hit = [
                    f"{int((x.n_flagged > 0).sum())}/{len(x)} runs with a flag" for x in (ex, pa)
                ]
            else:
                hit = [f"{int(x.n_true_flagged.sum())}/{int(x.n_true.sum())}" for x in (ex, pa)]
            lines.append(
                f"| {variant.replace('_leader', '')} | {n} | {eta:g} | {_COND[cond]} | {len(ex)} "
                f"| {hit[0]} | {hit[1]} | {_fmt(ex.n_false.mean())} | {_fmt(pa.n_false.mean())} |"
            )
    return "\n".join(lines)


def _fpr_axis(ax) -> None:
    ax.set_xscale("symlog", linthresh=1e-3, linscale=0.5)
    ax.set_xlim(0, 1)
    ax.set_xticks([0, 1e-3, 1e-2, 1e-1, 1])
    ax.set_xticklabels(["0", "0.001", "0.01", "0.1", "1"])
    ax.set_ylim(-0.03, 1.03)


def roc_figure(df: pd.DataFrame, path: Path) -> None:
    """Sensitivity (perturbed leader flagged) against the fraction of followers flagged."""
    from matplotlib.figure import Figure

    cuts = np.unique(np.concatenate([np.geomspace(1e-12, 1.0, 121), [FDR]]))
    fig = Figure(figsize=(10, 4.2))
    axes = fig.subplots(1, 2)
    styles = {"exact": "-", "paper": "--"}
    pert = df[df.variant == "perturbed_leader"]

    def curve(sub: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
        lq = sub.leader_q.to_numpy()
        fq = np.concatenate([np.array(s.split(), float) for s in sub.follower_q])
        return (
            np.array([(fq <= c).mean() for c in cuts]),
            np.array([(lq <= c).mean() for c in cuts]),
        )

    ax = axes[0]
    for n, color in zip(sorted(pert.N.unique()), ("C0", "C1", "C2"), strict=False):
        for form in ("exact", "paper"):
            sub = pert[(pert.N == n) & (pert.form == form) & (pert.condition == "clean")]
            fpr, tpr = curve(sub)
            ax.step(fpr, tpr, styles[form], where="post", color=color, label=f"N={n}, {form}")
            k = np.searchsorted(cuts, FDR)
            ax.plot(fpr[k], tpr[k], "o", color=color, ms=4)
    ax.set(xlabel="followers flagged (fraction)", ylabel="leader flagged (fraction of runs)",
           title="(a) clean, every η")  # fmt: skip
    _fpr_axis(ax)
    ax.legend(fontsize=7)
    ax = axes[1]
    for cond, color in zip(("clean", "noise", "subsample", "short"), ("k", "C3", "C4", "C5"),
                           strict=True):  # fmt: skip
        for form in ("exact", "paper"):
            sub = pert[(pert.eta == ROBUST_ETA) & (pert.form == form) & (pert.condition == cond)]
            if sub.empty:
                continue
            fpr, tpr = curve(sub)
            ax.step(fpr, tpr, styles[form], where="post", color=color, label=f"{cond}, {form}")
            k = np.searchsorted(cuts, FDR)
            ax.plot(fpr[k], tpr[k], "o", color=color, ms=4)
    ax.set(xlabel="followers flagged (fraction)",
           title=f"(b) η = {ROBUST_ETA:g}, every N: conditions")  # fmt: skip
    _fpr_axis(ax)
    ax.legend(fontsize=7)
    fig.suptitle(
        "Perturbed leader: ROC of the leadership test (cut on the BH q-value; dots: q = 0.1)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/leadership_ground_truth", help="output folder")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes")
    ap.add_argument("--quick", action="store_true", help="a few small runs (smoke test)")
    ap.add_argument("--replot", action="store_true", help="redraw from --out/runs.csv")
    args = ap.parse_args()
    if args.replot:
        df = pd.read_csv(Path(args.out) / "runs.csv", keep_default_na=True)
        roc_figure(df, Path(args.out) / "roc.png")
        print(summarise(df))
        return
    if args.jobs < 1:
        raise SystemExit(f"--jobs must be >= 1, got {args.jobs}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    todo = tasks(args.quick)
    print(f"{len(todo)} recordings on {args.jobs} worker(s); {cpu_model()}; "
          f"load {os.getloadavg()[0]:.1f}", flush=True)  # fmt: skip
    t0 = time.perf_counter()
    rows: list[dict] = []
    with ProcessPoolExecutor(args.jobs) as pool:
        for k, result in enumerate(pool.map(run_task, todo)):
            rows += result
            if (k + 1) % 10 == 0 or k + 1 == len(todo):
                print(f"  {k + 1}/{len(todo)} recordings, {time.perf_counter() - t0:.0f} s",
                      flush=True)  # fmt: skip
    wall = time.perf_counter() - t0
    df = pd.DataFrame(rows)
    df.to_csv(out / "runs.csv", index=False)
    table = summarise(df)
    cpu = df.drop_duplicates(["variant", "L", "eta", "seed"]).task_wall_s.sum()
    footer = (
        f"\n\n{len(todo)} recordings, {len(df) // 2} analyses x 2 null forms; wall time "
        f"{wall / 60:.1f} min on {args.jobs} worker(s) (sum of task wall times "
        f"{cpu / 60:.1f} min); {cpu_model()}; load average at the end "
        f"{os.getloadavg()[0]:.1f}; python {sys.version.split()[0]}"
    )
    (out / "table.md").write_text(table + footer + "\n")
    roc_figure(df, out / "roc.png")
    print(table + footer)


if __name__ == "__main__":
    main()
