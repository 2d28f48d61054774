"""The report's figures: the paper's Figures 5–8 with our data, and two time series.

One convention in every figure: colour by law, line style by simulator (solid
LIGGGHTS, dashed YADE), so the same law in two codes reads as one colour. Lines
are means over seeds and the band around a line is the range (min–max) over
seeds; a point without a band ran one seed. Factor levels that ran in one
simulator only are labelled on the figure. Legends sit below the axes.
"""

from __future__ import annotations

import json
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

#: One colour per law (matplotlib's tab10), one line style and marker per simulator.
LAW_COLOURS = {"none": "#7f7f7f", "sjkr": "#d62728", "sjkr2": "#1f77b4",
               "sjkr2_paper": "#9467bd", "linear": "#2ca02c"}
SIM_STYLE = {"liggghts": {"linestyle": "-", "marker": "o"},
             "yade": {"linestyle": "--", "marker": "s"}}
#: The factor figures' rows.
FACTOR_METRICS = ("max_punch_force", "eliminated_contacts_percent", "wall_time")


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def colour(law: str) -> str:
    """The colour of a law in every figure."""
    return LAW_COLOURS.get(law, "#8c564b")


def _legend(fig: Any, laws: list[str], sims: list[str]) -> None:
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=colour(law), linewidth=6, label=law) for law in laws]
    handles += [Line2D([], [], color="0.2", label=SIMULATOR_NAMES.get(s, s), **SIM_STYLE[s])
                for s in sims if s in SIM_STYLE]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8,
               frameon=False)


def _log_if_wide(ax: Any, values: pd.Series) -> None:
    """A log y axis when the values span more than a decade (costs across speeds)."""
    v = values[values > 0]
    if len(v) and v.max() > 10.0 * v.min():
        ax.set_yscale("log")


def _level_label(x: float) -> str:
    return f"{x:.3g}"


def figure_factor(ok: pd.DataFrame, factor: str, path: Path) -> bool:
    """Max force, eliminated contacts and cost against one factor of Table 2 (the paper's
    Figures 5–7), one column per PSD with at least two levels; False when none has."""
    setups, xcol, xlabel, logx = FACTORS[factor]
    data = ok[ok["setup"].isin(setups)]
    psds = [p for p, g in data.groupby("psd") if g["setup"].nunique() >= 2]
    if not psds:
        return False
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
                ax.plot(s.index, s["mean"], color=colour(law), markersize=4,
                        **SIM_STYLE.get(sim, {}))
                if (s["count"] > 1).any():
                    ax.fill_between(s.index, s["min"], s["max"], color=colour(law),
                                    alpha=0.15, linewidth=0)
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
    _legend(fig, laws, sims)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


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
    one standard deviation over those jobs."""
    if ok.empty:
        return False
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
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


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
    if ok.empty:
        return False
    first = ok.sort_values(["setup", "psd", "seed"]).iloc[0]
    sel = ok[(ok["setup"] == first["setup"]) & (ok["psd"] == first["psd"])
             & (ok["seed"] == first["seed"])]
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4.6))
    laws, sims = set(), set()
    for _, row in sel.iterrows():
        got = _series(out, row["job_id"])
        if got is None:
            continue
        ts = got[0]
        ts = ts[ts["stage"] == "compaction"]
        ax.plot(1000.0 * ts["punch_gap"], ts["punch_force"], color=colour(row["law"]),
                linestyle=SIM_STYLE.get(row["simulator"], {}).get("linestyle", "-"))
        laws.add(row["law"])
        sims.add(row["simulator"])
    if not laws:
        plt.close(fig)
        return False
    ax.invert_xaxis()
    ax.set_xlabel("punch gap (mm)")
    ax.set_ylabel("punch force (N)")
    ax.grid(alpha=0.3)
    ax.set_title(f"setup {first['setup']}, {first['psd']}, seed {first['seed']}: compaction",
                 fontsize=9)
    _legend(fig, law_order(laws), [s for s in SIMULATORS if s in sims])
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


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
    if ok.empty:
        return False
    frame = ok.assign(creation=ok["creation"].fillna("per-simulator") if "creation" in ok
                      else "per-simulator")
    key = ["setup", "psd", "seed", "creation"]
    for group, sel in frame.sort_values(key).groupby(key, sort=False):
        series = []
        for _, row in sel.sort_values("model").iterrows():
            got = _series(out, row["job_id"])
            if got is None or not set(AFTER_REMOVAL) <= set(got[0].columns):
                continue  # no series, or measured before these columns were recorded
            sel_ts, times = after_removal(*got)
            if not sel_ts.empty:
                law, sim = str(row["model"]).split("/")
                series.append((law, sim, sel_ts, times))
        if not series:
            continue
        plt = _plt()
        fig, axes = plt.subplots(len(AFTER_REMOVAL), 1, figsize=(6.5, 9.0), sharex=True)
        for law, sim, ts, _ in series:
            for ax, (col, (_, scale, _)) in zip(axes, AFTER_REMOVAL.items(), strict=True):
                ax.plot(1000.0 * ts["t_after"], scale * ts[col], color=colour(law),
                        linestyle=SIM_STYLE.get(sim, {}).get("linestyle", "-"))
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
                [s for s in SIMULATORS if s in {x[1] for x in series}])
        fig.tight_layout(rect=(0, 0.04, 1, 1))
        fig.savefig(path, dpi=90)
        plt.close(fig)
        return True
    return False
