"""Figures of the tracked-data analysis: Fig. 1 (threshold scan), Fig. 2 (distributions and
collapses), Fig. 3 (leadership) and SF1 (leadership against the threshold).

Each takes a :class:`~cascadesweep.analysis.tracks.TrackAnalysis` (with its
exponents, :func:`~cascadesweep.analysis.tracks.fit_track_exponents`) and
returns a multi-panel :class:`matplotlib.figure.Figure`; the job
(:mod:`cascadesweep.jobs.tracks`) saves them.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import xarray as xr
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from cascadesweep.analysis.distributions import ccdf
from cascadesweep.analysis.nullmodel import null_duration_ccdf, null_size_ccdf
from cascadesweep.analysis.tracks import TrackAnalysis
from cascadesweep.catalogue import turning_bin_edges
from cascadesweep.plots._figure import no_minor_labels

if TYPE_CHECKING:
    from cascadesweep.analysis.collapse import CollapseResult

__all__ = [
    "plot_distributions",
    "plot_leadership",
    "plot_leadership_vs_threshold",
    "plot_threshold_scan",
]


def _pick(thresholds: np.ndarray, n: int, interval: tuple[float, float] | None) -> list[int]:
    """Indices of at most ``n`` thresholds spread over the interval (or over all)."""
    idx = np.arange(thresholds.size)
    if interval is not None:
        inside = idx[(thresholds >= interval[0] - 1e-12) & (thresholds <= interval[1] + 1e-12)]
        if inside.size:
            idx = inside
    if idx.size <= n:
        return [int(i) for i in idx]
    return [int(i) for i in idx[np.round(np.linspace(0, idx.size - 1, n)).astype(int)]]


def _records_at(ds: xr.Dataset, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    sel = np.isclose(ds["threshold"].values, threshold)
    return ds["size"].values[sel], ds["duration"].values[sel]


def plot_threshold_scan(result: TrackAnalysis) -> Figure:
    """Fig. 1: P(phi), active counts over time, number of avalanches, sigma/mu of s and t."""
    cat, scan = result.catalogue, result.scan
    thr = scan["threshold"].values
    fig = Figure(figsize=(10, 8))
    ax = fig.subplots(2, 2)
    fig.subplots_adjust(left=0.08, right=0.97, bottom=0.07, top=0.92, hspace=0.3, wspace=0.25)
    hist = cat["turning_hist"].values.astype(float)
    edges = turning_bin_edges(hist.size)
    coarse = np.geomspace(max(edges[1], 1e-4), np.pi, 60)
    phi = result.phi.values
    vals = phi[np.isfinite(phi)]
    dens, e = np.histogram(vals, bins=np.concatenate([[0.0], coarse]), density=True)
    mid = np.sqrt(e[1:] * np.maximum(e[:-1], e[1] / 10))
    ax[0, 0].loglog(mid[dens > 0], dens[dens > 0], "o-", ms=3)
    ax[0, 0].set(xlabel=r"$\varphi$ (rad)", ylabel=r"$P(\varphi)$", title="(a) turning angles")
    act = cat["activity"].values
    fps = result.source.get("fps", float("nan"))
    for k in _pick(thr, 4, result.interval):
        ax[0, 1].plot(
            np.arange(act.shape[1]), act[k], lw=0.7, label=rf"$\varphi_{{th}}$={thr[k]:.2f}"
        )
    ax[0, 1].set(xlabel="frame", ylabel="active individuals", title="(b) activity")
    ax[0, 1].legend(fontsize=7)
    ax[1, 0].semilogy(thr, np.maximum(scan["n_avalanches"].values, 0.5), "o-", label="data")
    ax[1, 0].semilogy(
        thr,
        np.maximum(scan["null_n_avalanches"].values, 0.5),
        "o--",
        mfc="none",
        label="randomised",
    )
    ax[1, 0].axhline(result.settings.min_avalanches, color="grey", lw=0.8)
    ax[1, 0].set(xlabel=r"$\varphi_{th}$", ylabel="avalanches", title="(c) number of avalanches")
    for key, lab in (("size", "s"), ("duration", "t")):
        ax[1, 1].plot(thr, scan[f"rel_fluct_{key}"].values, "o-", label=f"{lab} data")
        ax[1, 1].plot(
            thr, scan[f"null_rel_fluct_{key}"].values, "o--", mfc="none", label=f"{lab} randomised"
        )
    ax[1, 1].axhline(result.settings.min_fluctuation, color="grey", lw=0.8)
    ax[1, 1].set(
        xlabel=r"$\varphi_{th}$", ylabel=r"$\sigma/\mu$", title="(d) relative fluctuations"
    )
    for a in (ax[1, 0], ax[1, 1]):
        if result.interval is not None:
            for v in result.interval:
                a.axvline(v, color="k", ls=":", lw=0.8)
        a.legend(fontsize=7)
    unit = f" at {fps:g} fps" if np.isfinite(fps) else ""
    fig.suptitle(
        f"{result.source.get('source_software', '')}: {len(result.individuals)} "
        f"individuals, {result.source.get('n_frames')} frames{unit}"
    )
    return fig


def plot_distributions(result: TrackAnalysis) -> Figure:
    """Fig. 2: P_c(s), P_c(t) (data, randomised and analytic null), collapses, <s>_t."""
    fig = Figure(figsize=(14, 8))
    ax = fig.subplots(2, 3)
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.08, top=0.95, hspace=0.3, wspace=0.28)
    _draw_ccdfs_and_mean_sizes(ax, result)
    ax[0, 0].set(xlabel="s", ylabel=r"$P_c(s)$", title="(a) sizes (open: randomised, --: analytic)")
    ax[0, 1].set(xlabel="t", ylabel=r"$P_c(t)$", title="(b) durations")
    ax[0, 0].legend(title=r"$\varphi_{th}$", fontsize=7)
    ax[1, 2].set(xlabel="t", ylabel=r"$\bar s_t$", title=r"(e) $\bar s_t$ (--: $N q t/Q$)")
    for a, key, title in (
        (ax[1, 0], "s", "(c) size collapse"),
        (ax[1, 1], "t", "(d) duration collapse"),
    ):
        _draw_collapse(a, result.exponents.get(f"_collapse_{key}"), key, title)
    ax[1, 0].legend(fontsize=7) if result.exponents.get("_collapse_s") is not None else None
    ax[0, 2].axis("off")
    _draw_exponent_table(ax[0, 2], result.exponents)
    for a in fig.axes:
        no_minor_labels(a)
    return fig


def _draw_ccdfs_and_mean_sizes(ax: np.ndarray, result: TrackAnalysis) -> None:
    """Panels a, b and e at six thresholds: data and randomised CCDFs, the analytic null, <s>_t."""
    thr = result.scan["threshold"].values
    picks = _pick(thr, 6, result.interval)
    colors = colormaps["viridis"](np.linspace(0, 0.9, max(len(picks), 1)))
    q = result.null_model["q"].values
    Q = result.null_model["Q"].values
    for c, k in zip(colors, picks, strict=False):
        s, t = _records_at(result.catalogue, thr[k])
        ns, nt = _records_at(result.null_catalogue, thr[k])
        for a, x, nx, kind in ((ax[0, 0], s, ns, "s"), (ax[0, 1], t, nt, "t")):
            if x.size:
                a.loglog(*ccdf(x), "o", ms=3, color=c, label=rf"{thr[k]:.2f}")
            if nx.size:
                a.loglog(*ccdf(nx), "o", ms=3, mfc="none", color=c)
            grid = np.unique(np.geomspace(1, max(x.max() if x.size else 2, 2), 50).round())
            model = null_size_ccdf(grid, q[k]) if kind == "s" else null_duration_ccdf(grid, Q[k])
            a.loglog(grid, model, "--", color=c, lw=0.8)
        if t.size:
            ts = np.unique(t)
            ms = np.array([s[t == v].mean() for v in ts])
            ax[1, 2].loglog(ts, ms, "o", ms=3, color=c)
        if nt.size:
            nts = np.unique(nt)
            nms = np.array([ns[nt == v].mean() for v in nts])
            ax[1, 2].loglog(nts, nms, "o", ms=3, mfc="none", color=c)
            ax[1, 2].loglog(nts, nts * q[k].sum() / Q[k], "--", color=c, lw=0.8)


def _draw_collapse(a: Axes, res: CollapseResult | None, key: str, title: str) -> None:
    """Panel c or d: the collapse of ``key`` ("s" or "t") across thresholds, or why none."""
    a.set_title(title)
    if res is None:
        a.text(0.5, 0.5, "no collapse\n(no threshold interval)", ha="center", transform=a.transAxes)
        return
    for c, (X, Y), lam in zip(
        colormaps["viridis"](np.linspace(0, 0.9, len(res.control))),
        res.rescaled(),
        res.control,
        strict=True,
    ):
        a.loglog(X, Y, "o-", ms=3, color=c, label=f"{lam:.2f}")
    a.set(
        xlabel=rf"${key}\,\varphi_{{th}}^{{\sigma_{key}}}$",
        ylabel=rf"$\varphi_{{th}}^{{\sigma_{key}(1-\tau_{key})}} P_c({key})$",
    )
    a.text(
        0.05,
        0.05,
        rf"$\tau_{key}$={res.tau:.2f}, $\sigma_{key}$={res.exponent:.2f}",
        transform=a.transAxes,
    )


def _draw_exponent_table(a: Axes, ex: dict[str, Any]) -> None:
    """The fitted exponents with their bootstrap errors as a small table (or why none)."""
    names = {
        "tau_s": r"$\tau_s$",
        "sigma_s": r"$\sigma_s$",
        "tau_t": r"$\tau_t$",
        "sigma_t": r"$\sigma_t$",
        "m": "$m$",
    }
    rows = [
        [label, f"{ex[k]:.3f} ± {ex.get(k + '_err', float('nan')):.3f}"]
        for k, label in names.items()
        if isinstance(ex.get(k), float) and np.isfinite(ex[k])
    ]
    if rows:
        table = a.table(cellText=rows, colLabels=["exponent", "value ± error"], loc="upper center")
        table.scale(1, 1.4)
        a.set_title("exponents (bootstrap errors)")
    else:
        a.text(0.5, 0.5, "no exponents (no threshold interval)", ha="center")


def plot_leadership(result: TrackAnalysis, thresholds: Sequence[float] | None = None) -> Figure:
    """Fig. 3: chi_i per individual, coloured by participations, with the null mean and interval.

    One panel per threshold: the given ``thresholds`` (nearest analysed ones),
    or four spread over the chosen interval.
    """
    lead = result.leadership
    thr = lead["threshold"].values
    ks = (
        [int(np.argmin(np.abs(thr - t))) for t in thresholds]
        if thresholds is not None
        else _pick(thr, 4, result.interval)
    )
    fig = Figure(figsize=(9, 2.6 * len(ks)))
    axes = fig.subplots(len(ks), 1, squeeze=False)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.06, top=0.96, hspace=0.75)
    ind = np.arange(len(result.individuals))
    for a, k in zip(axes[:, 0], ks, strict=True):
        order = np.argsort(np.nan_to_num(lead["chi_null_mean"].values[k], nan=0))
        lo = lead["chi_null_low"].values[k][order]
        hi = lead["chi_null_high"].values[k][order]
        a.fill_between(
            ind, lo, hi, color="0.85", step="mid", label=f"{lead.attrs['level']:.0%} null"
        )
        a.plot(ind, lead["chi_null_mean"].values[k][order], "k-", lw=1, label="null mean")
        sc = a.scatter(
            ind,
            lead["chi"].values[k][order],
            c=lead["n_participated"].values[k][order],
            cmap="plasma",
            s=18,
            zorder=3,
        )
        out = lead["outside"].values[k][order]
        a.scatter(
            ind[out],
            lead["chi"].values[k][order][out],
            facecolors="none",
            edgecolors="r",
            s=60,
            zorder=4,
            label="outside",
        )
        a.set(ylabel=r"$\chi_i$", title=rf"$\varphi_{{th}}$ = {thr[k]:.2f}")
        a.set_xticks(ind, [result.individuals[i] for i in order], rotation=90, fontsize=7)
        fig.colorbar(sc, ax=a, label=r"$N_\alpha$")
        a.legend(fontsize=6, loc="upper left")
    return fig


def plot_leadership_vs_threshold(result: TrackAnalysis) -> Figure:
    """SF1: chi_i against the threshold, individuals outside the null interval highlighted."""
    lead = result.leadership
    thr = lead["threshold"].values
    fig = Figure(figsize=(8, 5))
    a = fig.add_subplot()
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.1, top=0.93)
    chi = lead["chi"].values
    flagged = np.flatnonzero(lead["outside"].values.any(axis=0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # thresholds where nobody took part
        band_lo = np.nanmean(lead["chi_null_low"].values, axis=1)
        band_hi = np.nanmean(lead["chi_null_high"].values, axis=1)
    a.fill_between(
        thr, band_lo, band_hi, color="0.85", label="null interval (mean over individuals)"
    )
    for i in range(chi.shape[1]):
        if i in flagged:
            a.plot(thr, chi[:, i], "o-", ms=3, lw=1.2, label=result.individuals[i])
        else:
            a.plot(thr, chi[:, i], "-", color="0.6", lw=0.6)
    a.set(xlabel=r"$\varphi_{th}$", ylabel=r"$\chi_i$", title="leadership against threshold")
    a.legend(fontsize=6, ncol=2)
    return fig
