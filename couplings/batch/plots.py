"""Report plots of the batch studies (matplotlib, Agg): stability maps, P(bounce), histograms, Sobol bars."""
from __future__ import annotations

import threading
from pathlib import Path
from typing import Dict, Optional, Sequence

import numpy as np

__all__ = ["stability_map", "bounce_probability", "gcrit_histogram", "sobol_bars", "warm_up"]

_BOUNCE_COLOR = "#d62728"
#: pyplot is not thread-safe: :func:`warm_up` (a background thread) and the first plot never overlap.
_LOCK = threading.Lock()
_PLOTTING = False     # set by the first plot: warm_up has nothing left to do and must not draw beside it


def _pyplot():
    global _PLOTTING
    with _LOCK:         # waits for a warm-up in progress
        _PLOTTING = True
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    return plt


def warm_up() -> None:
    """Import matplotlib (Agg) and draw a throw-away figure with text (its font set-up), about 0.8 s that
    a batch run's plots otherwise take after the run; :class:`~couplings.batch.runner.RunSettings`
    ``while_running`` calls it in a background thread while the workers compute.  A no-op once a plot
    has started."""
    import io
    with _LOCK:
        if _PLOTTING:
            return
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(2.0, 2.0))
        ax.plot([0.0, 1.0], [0.0, 1.0], label="warm-up")
        ax.set_xlabel("x [-]")
        ax.set_title("warm-up")
        ax.legend()
        fig.tight_layout()
        fig.savefig(io.BytesIO(), format="png", dpi=20)
        plt.close(fig)


def _wrap(text: str, width: int = 70) -> str:
    """A title on as many lines as the figure width needs (a long one was clipped on the right)."""
    import textwrap
    return textwrap.fill(text, width)


def _label(name: str, unit: str) -> str:
    pretty = {"gearing": "gearing G", "actuator_tau": "actuator time constant τ", "delay": "pitch delay"}
    return f"{pretty.get(name, name)} [{unit}]"


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return path


def stability_map(ds, x: str, y: Optional[str], path: Path, title: str = "") -> Path:
    """G_crit over one or two swept parameters, bounce-prone region shaded.

    ``ds`` is the sweep's :func:`couplings.batch.sweep.to_dataset`.  Swept
    parameters other than the axes are reduced by the minimum of G_crit
    (the worst case over them, stated in the title).  The bounce-prone region
    is ``G >= G_crit``: with gearing on an axis, the area above the G_crit
    curve; otherwise where G_crit is below the largest swept gearing (or the
    study gearing).
    """
    plt = _pyplot()
    gc = ds["critical_gearing"]
    axes = [a for a in (x, y) if a]
    # an axis with one value carries no map: reduce over it like the other parameters (a 1-point grid is a
    # marker, not a contour plot contourf cannot draw)
    axes = [a for a in axes if ds[a].size > 1] or axes[:1]
    x, y = axes[0], (axes[1] if len(axes) > 1 else None)
    others = [d for d in gc.dims if d not in axes]
    g_axis = "gearing" in axes
    reduce_dims = [d for d in others if d != "gearing"] + ([] if g_axis else [d for d in others if d == "gearing"])
    g_run = float(ds["gearing"].max())
    gmin = gc.min(dim=reduce_dims) if reduce_dims else gc
    note = f" (worst case over {', '.join(reduce_dims)})" if [d for d in reduce_dims if d != "gearing"] else ""
    fig, ax = plt.subplots(figsize=(7.2, 5.2))
    if len(axes) == 1 or (g_axis and len(axes) == 2):
        par = [a for a in axes if a != "gearing"][0] if len(axes) == 2 else axes[0]
        line = gmin.min(dim=[d for d in gmin.dims if d != par]) if len(gmin.dims) > 1 else gmin
        xs = ds[par].values
        ys = np.where(np.isfinite(line.values), line.values, np.nan)
        ax.plot(xs, ys, "k-" if xs.size > 1 else "ko", lw=2, label="critical gearing $G_{crit}$")
        top = np.nanmax(ys) * 1.3 if np.isfinite(ys).any() else 1.0
        if g_axis:
            top = max(top, float(ds["gearing"].max()))
        ax.fill_between(xs, np.where(np.isfinite(ys), ys, top), top, color=_BOUNCE_COLOR, alpha=0.25,
                        label="bounce-prone ($G \\geq G_{crit}$)")
        if not g_axis and np.isfinite(g_run):
            ax.axhline(g_run, color="tab:blue", ls="--", label=f"run gearing G = {g_run:g}")
        ax.set_xlabel(_label(par, ds[par].attrs.get("units", "")))
        ax.set_ylabel("gearing [rad/rad]")
        ax.set_ylim(0, top)
        if xs.size > 1:
            ax.set_xlim(xs.min(), xs.max())
        else:  # one configuration: a margin around it (identical limits would make matplotlib warn)
            half = max(abs(float(xs[0])) * 0.1, 1e-3)
            ax.set_xlim(float(xs[0]) - half, float(xs[0]) + half)
        ax.legend(loc="best", fontsize=9)
    else:
        from matplotlib.patches import Patch
        from matplotlib.ticker import MaxNLocator
        data = gmin.transpose(y, x).values
        X, Y = ds[x].values, ds[y].values
        finite = np.isfinite(data)
        masked = np.where(finite, data, np.nan)
        levels = MaxNLocator(12).tick_values(np.nanmin(masked), np.nanmax(masked)) if finite.any() else 10
        cf = ax.contourf(X, Y, masked, levels=levels, cmap="viridis_r")
        cs = ax.contour(X, Y, masked, levels=levels, colors="k", linewidths=0.5, alpha=0.7)
        ax.clabel(cs, fmt="%.3g", fontsize=7)
        fig.colorbar(cf, ax=ax, label="critical gearing $G_{crit}$ [rad/rad]")
        handles = []
        if np.isfinite(g_run) and finite.any() and np.nanmin(masked) < g_run:
            ax.contourf(X, Y, masked, levels=[np.nanmin(masked) - 1.0, g_run], colors="none", hatches=["///"])
            ax.contour(X, Y, masked, levels=[g_run], colors=_BOUNCE_COLOR, linewidths=2.2)
            handles = [Patch(facecolor="none", edgecolor=_BOUNCE_COLOR, hatch="///", lw=2,
                             label=f"bounce-prone at G = {g_run:g} ($G_{{crit}} \\leq G$)")]
        if np.isfinite(g_run) and handles:
            ax.legend(handles=handles, loc="lower right", fontsize=8, framealpha=0.9)
        ax.set_xlabel(_label(x, ds[x].attrs.get("units", "")))
        ax.set_ylabel(_label(y, ds[y].attrs.get("units", "")))
    ax.grid(True, alpha=0.3)
    ax.set_title(_wrap((title or "Collective-bounce stability map") + note), fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def scatter_map(table: Dict[str, np.ndarray], gcrit: np.ndarray, gearing: np.ndarray, x: str, y: str,
                units: Dict[str, str], path: Path, title: str = "") -> Path:
    """Random / LHS samples: G_crit colour-coded, bounce-prone samples (G >= G_crit) ringed."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.2, 5.2))
    fin = np.isfinite(gcrit)
    sc = ax.scatter(table[x][fin], table[y][fin], c=gcrit[fin], s=14, cmap="viridis_r")
    fig.colorbar(sc, ax=ax, label="critical gearing $G_{crit}$ [rad/rad]")
    prone = fin & (gearing >= gcrit)
    if prone.any():
        ax.scatter(table[x][prone], table[y][prone], s=40, facecolors="none", edgecolors=_BOUNCE_COLOR,
                   label=f"bounce-prone ($G \\geq G_{{crit}}$): {int(prone.sum())}")
    if (~fin).any():
        ax.scatter(table[x][~fin], table[y][~fin], marker="x", color="grey", s=14, label="no G_crit / invalid")
    ax.set_xlabel(_label(x, units.get(x, "")))
    ax.set_ylabel(_label(y, units.get(y, "")))
    ax.grid(True, alpha=0.3)
    if prone.any() or (~fin).any():
        ax.legend(loc="best", fontsize=8)
    ax.set_title(_wrap(title or "Collective-bounce samples"), fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def bounce_probability(gearing: np.ndarray, p: np.ndarray, lo: np.ndarray, hi: np.ndarray, path: Path,
                       marks: Sequence[tuple] = (), what: str = "pilots", title: str = "") -> Path:
    """P(bounce | G) with its confidence band; ``marks`` = [(G, label), ...] vertical lines."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.2, 4.8))
    ax.fill_between(gearing, 100 * lo, 100 * hi, color="tab:blue", alpha=0.25, label="95 % confidence interval")
    ax.plot(gearing, 100 * p, color="tab:blue", lw=2, label=f"fraction of {what} with $G_{{crit}} < G$")
    for (g, label), ls in zip(marks, ("--", ":", "-.")):
        ax.axvline(g, color="k", ls=ls, lw=1, label=label)
    ax.set_xlabel("gearing G [rad/rad]")
    ax.ticklabel_format(axis="x", useOffset=False)
    ax.tick_params(axis="x", labelrotation=20)
    ax.set_ylabel("P(bounce | G) [%]")
    ax.set_ylim(-2, 102)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(_wrap(title or "Bounce probability versus gearing"), fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def gcrit_histogram(gcrit: np.ndarray, path: Path, what: str = "pilots", title: str = "",
                    groups: Optional[Dict[str, np.ndarray]] = None) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.2, 4.6))
    fin = np.isfinite(gcrit)
    bins = np.histogram_bin_edges(gcrit[fin], bins=40) if fin.sum() > 1 else 10
    if groups:
        for label, mask in groups.items():
            ax.hist(gcrit[fin & mask], bins=bins, alpha=0.6, label=f"{label} ({int((fin & mask).sum())})")
        ax.legend(fontsize=8)
    else:
        ax.hist(gcrit[fin], bins=bins, color="tab:blue", alpha=0.8)
    ax.set_xlabel("critical gearing $G_{crit}$ [rad/rad]")
    ax.ticklabel_format(axis="x", useOffset=False)
    ax.tick_params(axis="x", labelrotation=20)
    ax.set_ylabel(f"number of {what} (count per bin)")
    from matplotlib.ticker import MaxNLocator
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts: whole numbers, never 0.5 of a pilot
    ax.grid(True, alpha=0.3)
    ax.set_title(title or f"$G_{{crit}}$ over {int(fin.sum())} {what}", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def sobol_bars(names: Sequence[str], S1, S1c, ST, STc, path: Path, title: str = "") -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(names) + 2), 4.6))
    x = np.arange(len(names))
    ax.bar(x - 0.18, S1, 0.36, yerr=S1c, capsize=3, label="first order $S_1$")
    ax.bar(x + 0.18, ST, 0.36, yerr=STc, capsize=3, label="total $S_T$")
    ax.set_xticks(x)
    ax.set_xticklabels(names, rotation=20, ha="right")
    ax.set_ylabel("Sobol index [-]")
    ax.axhline(0, color="k", lw=0.6)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(_wrap(title or "What drives G_crit (Sobol indices, 95 % bootstrap intervals)"), fontsize=10)
    fig.tight_layout()
    return _save(fig, path)
