"""The report's figures: the paper's Figures 5–8 with our data, and two time series.

One convention in every figure: colour by law, line style by simulator (solid
LIGGGHTS, dashed YADE), so the same law in two codes reads as one colour. Lines
are means over seeds and the band around a line is the range (min–max) over
seeds; each marker is one job (circle LIGGGHTS, square YADE), so a level without a
band ran one seed. A job's marker is hollow when the job is flagged unstable and
crossed (×) when its timestep exceeds its bed's limit at maximum compaction — the
two facts of :mod:`comparison.report.stability`, read from there, never recomputed;
the legend says how many jobs of the figure each applies to. Factor levels that ran
in one simulator only are labelled on the figure. Legends sit below the axes.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from comparison.layout import SETUP_FILE
from comparison.measure import results
from comparison.report.data import (
    FACTORS,
    METRICS,
    SIMULATOR_NAMES,
    SIMULATORS,
    law_order,
    single_simulator_levels,
)
from comparison.report.stability import beyond_limit, flagged_unstable

#: One colour per law (matplotlib's tab10), one line style and marker per simulator.
LAW_COLOURS = {"none": "#7f7f7f", "sjkr": "#d62728", "sjkr2": "#1f77b4",
               "sjkr2_paper": "#9467bd", "linear": "#2ca02c"}
SIM_STYLE = {"liggghts": {"linestyle": "-", "marker": "o"},
             "yade": {"linestyle": "--", "marker": "s"}}
#: The factor figures' rows.
FACTOR_METRICS = ("max_punch_force", "eliminated_contacts_percent", "wall_time")
#: The mark over a job that ran beyond its bed's timestep limit.
BEYOND_MARKER = "x"
#: Marker area (points²) of a job in the factor figures.
JOB_SIZE = 30.0
#: The ``gid`` of the marker collections (kept in SVG output): the jobs, the hollow ones
#: (flagged unstable) and the × over those beyond their timestep limit.
GID_JOBS, GID_UNSTABLE, GID_BEYOND = "jobs", "jobs flagged unstable", "beyond timestep limit"
#: Height (inches) of one legend row at fontsize 8.
LEGEND_ROW = 0.22
#: Narrower figures (inches) stack the two marks' entries.
MARKS_ONE_ROW = 7.5


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def colour(law: str) -> str:
    """The colour of a law in every figure."""
    return LAW_COLOURS.get(law, "#8c564b")


@dataclass(frozen=True)
class Marks:
    """How many of a figure's jobs are flagged unstable and ran beyond their timestep
    limit (``measured``: how many have a measured limit)."""

    jobs: int
    unstable: int
    beyond: int
    measured: int

    @classmethod
    def of(cls, jobs: pd.DataFrame) -> Marks:
        """The marks of the jobs a figure draws."""
        ratio = (pd.to_numeric(jobs["timestep_limit_ratio"], errors="coerce")
                 if "timestep_limit_ratio" in jobs else pd.Series(dtype=float))
        return cls(jobs=len(jobs), unstable=int(flagged_unstable(jobs).sum()),
                   beyond=int(beyond_limit(jobs).sum()), measured=int(ratio.notna().sum()))

    def labels(self) -> tuple[str, str]:
        """The legend's two entries: hollow markers, then the × mark."""
        unstable = (f"hollow: flagged unstable ({self.unstable} of {self.jobs} jobs)"
                    if self.unstable else f"hollow: flagged unstable (none of {self.jobs} jobs)")
        if not self.measured:
            beyond = "×: dt over the timestep limit (limit not measured)"
        else:
            beyond = f"×: dt over the timestep limit ({self.beyond} of {self.measured} jobs)"
        return unstable, beyond


def _legend(fig: Any, laws: list[str], sims: list[str], marks: Marks | None = None) -> None:
    """Colours and simulators in one row at the bottom, the marks in a row above it."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=colour(law), linewidth=6, label=law) for law in laws]
    handles += [Line2D([], [], color="0.2", label=SIMULATOR_NAMES.get(s, s), **SIM_STYLE[s])
                for s in sims if s in SIM_STYLE]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8,
               frameon=False)
    if marks is not None:
        _marks_legend(fig, marks)


def _marks_legend(fig: Any, marks: Marks) -> None:
    """The hollow-marker and × entries, one legend row above the bottom one."""
    from matplotlib.lines import Line2D

    unstable, beyond = marks.labels()
    extra = [Line2D([], [], linestyle="none", marker="o", markersize=6, markerfacecolor="none",
                    markeredgecolor="0.2", label=unstable),
             Line2D([], [], linestyle="none", marker=BEYOND_MARKER, markersize=7, color="0.0",
                    label=beyond)]
    fig.legend(handles=extra, loc="lower center", ncol=_marks_columns(fig), fontsize=8,
               frameon=False, bbox_to_anchor=(0.5, LEGEND_ROW / fig.get_figheight()))


def _marks_columns(fig: Any) -> int:
    return 2 if fig.get_figwidth() >= MARKS_ONE_ROW else 1


def _bottom(fig: Any) -> float:
    """The fraction of the figure's height the legend takes, the marks' rows included."""
    rows = 1 + (3 - _marks_columns(fig))
    return (rows * LEGEND_ROW + 0.1) / fig.get_figheight()


def job_points(ax: Any, jobs: pd.DataFrame, x: pd.Series | np.ndarray, y: pd.Series,
               marker: str, face: str, edge: str, size: float = JOB_SIZE,
               cross: float = 0.8) -> None:
    """One marker per job at (x, y): filled with ``face``, hollow (face 'none') when the job
    is flagged unstable, with a black × (``cross`` times the marker's area) over it when it
    ran beyond its timestep limit."""
    x = pd.Series(np.asarray(x, dtype=float), index=jobs.index)
    y = pd.to_numeric(y, errors="coerce")
    unstable, beyond = flagged_unstable(jobs), beyond_limit(jobs)
    for hollow in (False, True):
        sel = unstable == hollow
        if sel.any():
            ax.scatter(x[sel], y[sel], marker=marker, s=size, linewidths=1.3, zorder=3,
                       facecolors="none" if hollow else face, edgecolors=edge,
                       gid=GID_UNSTABLE if hollow else GID_JOBS)
    if beyond.any():
        ax.scatter(x[beyond], y[beyond], marker=BEYOND_MARKER, s=cross * size, linewidths=0.9,
                   color="0.0", zorder=4, gid=GID_BEYOND)


def series_mark(ax: Any, unstable: bool, beyond: bool, x: float, y: float, law: str,
                sim: str) -> None:
    """A job's marks on its time series at (x, y): a hollow marker when it is flagged
    unstable, a black × when it ran beyond its timestep limit (nothing when neither)."""
    if unstable:
        ax.scatter([x], [y], marker=SIM_STYLE.get(sim, {}).get("marker", "o"), s=2 * JOB_SIZE,
                   linewidths=1.5, facecolors="none", edgecolors=colour(law), zorder=3,
                   gid=GID_UNSTABLE)
    if beyond:
        ax.scatter([x], [y], marker=BEYOND_MARKER, s=2 * JOB_SIZE, linewidths=1.2,
                   color="0.0", zorder=4, gid=GID_BEYOND)


def _flagged(jobs: pd.DataFrame) -> pd.DataFrame:
    """``jobs`` with the two marks as columns ``_unstable`` and ``_beyond``."""
    return jobs.assign(_unstable=flagged_unstable(jobs), _beyond=beyond_limit(jobs))


def _log_if_wide(ax: Any, values: pd.Series) -> None:
    """A log y axis when the values span more than a decade (costs across speeds)."""
    v = values[values > 0]
    if len(v) and v.max() > 10.0 * v.min():
        ax.set_yscale("log")


def _level_label(x: float) -> str:
    return f"{x:.3g}"


def _save(fig: Any, path: Path) -> bool:
    fig.savefig(path, dpi=90)
    _plt().close(fig)
    return True


def figure_factor(ok: pd.DataFrame, factor: str, path: Path) -> bool:
    """Max force, eliminated contacts and cost against one factor of Table 2 (the paper's
    Figures 5–7), one column per PSD with at least two levels; False when none has."""
    fig = draw_factor(ok, factor)
    return fig is not None and _save(fig, path)


def draw_factor(ok: pd.DataFrame, factor: str) -> Any:
    """The figure of :func:`figure_factor` (a matplotlib Figure), None when no PSD has two
    levels of the factor."""
    setups, xcol, xlabel, logx = FACTORS[factor]
    data = ok[ok["setup"].isin(setups)]
    psds = [p for p, g in data.groupby("psd") if g["setup"].nunique() >= 2]
    if not psds:
        return None
    plt = _plt()
    only = single_simulator_levels(ok, factor)
    fig, axes = plt.subplots(len(FACTOR_METRICS), len(psds), squeeze=False,
                             figsize=(4.6 * len(psds) + 0.6, 9.0))
    laws = law_order(data["law"])
    sims = [s for s in SIMULATORS if s in set(data["simulator"])]
    for j, psd in enumerate(psds):
        sub = data[data["psd"] == psd]
        levels = sorted(sub[xcol].dropna().unique())
        for i, metric in enumerate(FACTOR_METRICS):
            ax = axes[i][j]
            for (law, sim), g in sub.groupby(["law", "simulator"]):
                s = g.groupby(xcol)[metric].agg(["mean", "min", "max", "count"]).sort_index()
                style = SIM_STYLE.get(sim, {"linestyle": "-", "marker": "o"})
                ax.plot(s.index, s["mean"], color=colour(law), linestyle=style["linestyle"])
                if (s["count"] > 1).any():
                    ax.fill_between(s.index, s["min"], s["max"], color=colour(law),
                                    alpha=0.15, linewidth=0)
                job_points(ax, g, g[xcol], g[metric], style["marker"], colour(law),
                           colour(law))
            if logx:
                from matplotlib.ticker import NullFormatter

                ax.set_xscale("log")
                ax.xaxis.set_minor_formatter(NullFormatter())
            ax.set_xticks(levels, [_level_label(x) for x in levels] if i == 2 else [])
            if metric == "wall_time":
                _log_if_wide(ax, sub[metric])
            name, unit = METRICS[metric]
            ax.set_ylabel(f"{name} ({unit})", fontsize=9)
            ax.grid(alpha=0.3)
            if i == 0:
                title = psd
                if only.get(psd):
                    title += "\none simulator only: " + ", ".join(only[psd])
                ax.set_title(title, fontsize=8)
            if i == len(FACTOR_METRICS) - 1:
                ax.set_xlabel(xlabel)
    _legend(fig, laws, sims, Marks.of(data[data["psd"].isin(psds)]))
    fig.tight_layout(rect=(0, _bottom(fig), 1, 1))
    return fig


def matched_for_models(ok: pd.DataFrame) -> pd.DataFrame:
    """Per PSD, the jobs of the (setup, seed) pairs that every model of the PSD ran, so
    that the models' means compare the same conditions (all jobs where none is common)."""
    parts = []
    for _, g in ok.groupby("psd"):
        keys = [set(zip(m["setup"], m["seed"], strict=True)) for _, m in g.groupby("model")]
        common = set.intersection(*keys) if keys else set()
        mask = [(a, b) in common for a, b in zip(g["setup"], g["seed"], strict=True)]
        parts.append(g[mask] if common else g)
    return pd.concat(parts) if parts else ok


def figure_models(ok: pd.DataFrame, path: Path) -> bool:
    """Mean max force, eliminated contacts and cost per law, simulator and PSD (the
    paper's Figure 8), over the setups and seeds every model of the PSD ran; error bars:
    one standard deviation over those jobs; dark markers: the jobs themselves."""
    fig = draw_models(ok)
    return fig is not None and _save(fig, path)


def draw_models(ok: pd.DataFrame) -> Any:
    """The figure of :func:`figure_models` (a matplotlib Figure), None without jobs."""
    if ok.empty:
        return None
    plt = _plt()
    data = matched_for_models(ok)
    fig, axes = plt.subplots(1, len(FACTOR_METRICS), figsize=(13, 4.4))
    laws = law_order(data["law"])
    sims = [s for s in SIMULATORS if s in set(data["simulator"])]
    psds = sorted(data["psd"].unique())
    bars = [(law, sim) for law in laws for sim in sims]
    width = 0.8 / max(1, len(bars))
    for ax, metric in zip(axes, FACTOR_METRICS, strict=True):
        for k, (law, sim) in enumerate(bars):
            g = data[(data["law"] == law) & (data["simulator"] == sim)]
            s = g.groupby("psd")[metric].agg(["mean", "std"]).reindex(psds)
            ax.bar(np.arange(len(psds)) + k * width, s["mean"], width,
                   yerr=s["std"].fillna(0.0), capsize=2, color=colour(law),
                   edgecolor="0.2", hatch="//" if sim == "yade" else None,
                   alpha=0.55 if sim == "yade" else 0.9)
            # the jobs behind the bar, each a dark point right of its error bar (hollow:
            # unstable; a × wider than the point: beyond the timestep limit)
            at = g["psd"].map({p: i for i, p in enumerate(psds)}) + (k + 0.25) * width
            job_points(ax, g, at, g[metric], SIM_STYLE.get(sim, {}).get("marker", "o"),
                       "0.15", "0.15", size=14.0, cross=3.0)
        ax.set_xticks(np.arange(len(psds)) + 0.4 - width / 2, psds)
        name, unit = METRICS[metric]
        ax.set_ylabel(f"{name} ({unit})", fontsize=9)
        if metric == "wall_time":
            _log_if_wide(ax, data[metric])
        ax.grid(alpha=0.3, axis="y")
    from matplotlib.patches import Patch

    handles = [Patch(color=colour(law), label=law) for law in laws]
    handles += [Patch(facecolor="white", edgecolor="0.2", hatch="//" if s == "yade" else None,
                      label=SIMULATOR_NAMES.get(s, s)) for s in sims]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8,
               frameon=False)
    _marks_legend(fig, Marks.of(data))
    fig.tight_layout(rect=(0, _bottom(fig), 1, 1))
    return fig


def _series(out: Path, job_id: str) -> tuple[pd.DataFrame, dict[str, Any]] | None:
    try:
        ts = pd.read_csv(out / job_id / results.TIMESERIES_FILE)
        setup = json.loads((out / job_id / SETUP_FILE).read_text())
        # the schedule as run: settling until rest moves the later stages
        return ts, results.settled_setup(out / job_id, setup)
    except (OSError, ValueError):
        return None


def figure_force_gap(ok: pd.DataFrame, out: Path, path: Path) -> bool:
    """Punch force against punch gap during compaction for the first (setup, PSD, seed)."""
    fig = draw_force_gap(ok, out)
    return fig is not None and _save(fig, path)


def draw_force_gap(ok: pd.DataFrame, out: Path) -> Any:
    """The figure of :func:`figure_force_gap`, None when no job has its series. An unstable
    job's hollow marker sits where it turned unstable (its ``instability_gap``), the × of
    one beyond its timestep limit at maximum compaction (where the limit is measured)."""
    if ok.empty:
        return None
    first = ok.sort_values(["setup", "psd", "seed"]).iloc[0]
    sel = _flagged(ok[(ok["setup"] == first["setup"]) & (ok["psd"] == first["psd"])
                      & (ok["seed"] == first["seed"])])
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4.6))
    laws, sims, drawn = set(), set(), []
    for idx, row in sel.iterrows():
        got = _series(out, row["job_id"])
        if got is None:
            continue
        ts = got[0]
        ts = ts[ts["stage"] == "compaction"].reset_index(drop=True)
        gap, force = 1000.0 * ts["punch_gap"], ts["punch_force"]
        ax.plot(gap, force, color=colour(row["law"]),
                linestyle=SIM_STYLE.get(row["simulator"], {}).get("linestyle", "-"))
        if len(ts):
            # unstable: where it turned unstable (its instability gap), else at the end;
            # beyond the limit: at maximum compaction, where the limit is measured
            at = len(ts) - 1
            igap = pd.to_numeric(row.get("instability_gap"), errors="coerce")
            if not pd.isna(igap) and (ts["punch_gap"] <= igap).any():
                at = int((ts["punch_gap"] <= igap).idxmax())
            series_mark(ax, bool(row["_unstable"]), False, gap[at], force[at], row["law"],
                        row["simulator"])
            series_mark(ax, False, bool(row["_beyond"]), gap.iloc[-1], force.iloc[-1],
                        row["law"], row["simulator"])
        laws.add(row["law"])
        sims.add(row["simulator"])
        drawn.append(idx)
    if not laws:
        plt.close(fig)
        return None
    ax.invert_xaxis()
    ax.set_xlabel("punch gap (mm)")
    ax.set_ylabel("punch force (N)")
    ax.grid(alpha=0.3)
    ax.set_title(f"setup {first['setup']}, {first['psd']}, seed {first['seed']}: compaction",
                 fontsize=9)
    _legend(fig, law_order(laws), [s for s in SIMULATORS if s in sims], Marks.of(sel.loc[drawn]))
    fig.tight_layout(rect=(0, _bottom(fig), 1, 1))
    return fig


#: Timeseries columns the after-removal figure draws: column -> (label, scale, log y).
AFTER_REMOVAL = {
    "n_contacts": ("particle–particle contacts", 1.0, False),
    "bed_top": ("compact height, highest sphere top (mm)", 1000.0, False),
    "kinetic_energy": ("kinetic energy (J)", 1.0, True),
}


def after_removal(ts: pd.DataFrame, setup: dict[str, Any]) -> tuple[pd.DataFrame, list[float]]:
    """The rows of a job's ``timeseries.csv`` from matrix removal on, with ``t_after``
    (time since removal, s), and the instants after removal at which contacts are counted."""
    removal = float(setup["derived"]["matrix_removal_time"])
    times = [float(t) for t in setup["spec"]["process"]["contact_times"]]
    sel = ts[ts["time"] >= removal - 1e-12].copy()
    sel["t_after"] = sel["time"] - removal
    return sel.reset_index(drop=True), times


def figure_after_removal(ok: pd.DataFrame, out: Path, path: Path) -> bool:
    """Contacts, compact height and kinetic energy against time from matrix removal, one
    line per model, for the first (setup, PSD, seed, creation) whose series have them."""
    fig = draw_after_removal(ok, out)
    return fig is not None and _save(fig, path)


def draw_after_removal(ok: pd.DataFrame, out: Path) -> Any:
    """The figure of :func:`figure_after_removal`, None when no job has the series; a job's
    marks sit at the start of its series."""
    if ok.empty:
        return None
    frame = _flagged(ok).assign(creation=ok["creation"].fillna("per-simulator")
                                if "creation" in ok else "per-simulator")
    key = ["setup", "psd", "seed", "creation"]
    for group, sel in frame.sort_values(key).groupby(key, sort=False):
        series, drawn = [], []
        for idx, row in sel.sort_values("model").iterrows():
            got = _series(out, row["job_id"])
            if got is None or not set(AFTER_REMOVAL) <= set(got[0].columns):
                continue  # no series, or measured before these columns were recorded
            sel_ts, times = after_removal(*got)
            if not sel_ts.empty:
                law, sim = str(row["model"]).split("/")
                series.append((law, sim, sel_ts, times, bool(row["_unstable"]),
                               bool(row["_beyond"])))
                drawn.append(idx)
        if not series:
            continue
        plt = _plt()
        fig, axes = plt.subplots(len(AFTER_REMOVAL), 1, figsize=(6.5, 9.0), sharex=True)
        for law, sim, ts, _, unstable, beyond in series:
            for ax, (col, (_, scale, _)) in zip(axes, AFTER_REMOVAL.items(), strict=True):
                x, y = 1000.0 * ts["t_after"], scale * ts[col]
                ax.plot(x, y, color=colour(law),
                        linestyle=SIM_STYLE.get(sim, {}).get("linestyle", "-"))
                # the job's marks at the start of its series
                series_mark(ax, unstable, beyond, x.iloc[0], y.iloc[0], law, sim)
        for ax, (label, _, logy) in zip(axes, AFTER_REMOVAL.values(), strict=True):
            for t in series[0][3]:
                ax.axvline(1000.0 * t, color="0.4", linestyle=":", linewidth=1)
            if logy:
                ax.set_yscale("log")
            ax.set_ylabel(label, fontsize=8)
            ax.grid(alpha=0.3)
        axes[0].set_title("setup {}, {}, seed {}, creation {}: after matrix removal "
                          "(dotted: the two contact counting instants)".format(*group),
                          fontsize=8)
        axes[-1].set_xlabel("time since matrix removal (ms)")
        _legend(fig, law_order({s[0] for s in series}),
                [s for s in SIMULATORS if s in {x[1] for x in series}],
                Marks.of(frame.loc[drawn]))
        fig.tight_layout(rect=(0, _bottom(fig), 1, 1))
        return fig
    return None
