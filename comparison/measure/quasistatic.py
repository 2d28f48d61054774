"""Is the diametral test quasi-static? Its metrics against the platen speed, over seeds.

``python -m comparison.measure.quasistatic DIR [DIR ...]`` reads the finished jobs with a
diametral test in the campaign directories (each job's ``results.json`` and its
``setup.json``: PSD, law, simulator, platen speed), groups them by PSD, law and
simulator, and fits each metric against log2 of the platen speed by least squares
(:func:`per_halving`): the slope, in percent of the metric's mean, is how far the metric
moves when the speed halves, with its 90 % confidence interval. The test is quasi-static
in a metric when that interval lies within ±``--margin`` percent (default 2, the criterion
of docs/explanation/strength.md): a TOST on the slope. One seed per speed cannot tell the
speed from the chaos; several can.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from comparison.layout import RESULTS_FILE, SETUP_FILE

#: The metrics judged, and their names in the printed table.
METRICS = {"strength_peak_force": "peak force", "strength_plateau_force": "plateau force",
           "strength_peak_force_raw": "largest row"}
#: The criterion: a halving of the speed moves the metric by at most this [%].
MARGIN_PERCENT = 2.0


def per_halving(speed: np.ndarray, value: np.ndarray, margin_percent: float = MARGIN_PERCENT,
                ) -> dict[str, float | int | str]:
    """The least-squares change of ``value`` per halving of ``speed`` in percent of its
    mean, its 90 % confidence interval, and the verdict: ``quasi-static`` when the
    interval lies within ±``margin_percent``, ``speed-dependent`` when it excludes 0 and
    lies outside, else ``not shown``; ``n`` the jobs, ``speeds`` the distinct speeds."""
    x = -np.log2(np.asarray(speed, float))  # +1 per halving
    y = np.asarray(value, float)
    keep = np.isfinite(x) & np.isfinite(y)
    x, y = x[keep], y[keep]
    n, levels = len(x), len(np.unique(x))
    out: dict[str, float | int | str] = {"n": n, "speeds": levels, "mean": float(np.mean(y))
                                         if n else math.nan}
    if levels < 2 or n < 3:
        return {**out, "change_percent": math.nan, "ci_low": math.nan, "ci_high": math.nan,
                "verdict": "not shown"}
    fit = stats.linregress(x, y)
    scale = 100.0 / float(np.mean(y))
    stderr = 0.0 if np.ptp(y) == 0.0 else float(fit.stderr)  # scipy: nan for a constant
    half = float(stats.t.ppf(0.95, n - 2)) * stderr
    change, low, high = scale * fit.slope, scale * (fit.slope - half), scale * (fit.slope + half)
    if -margin_percent <= low and high <= margin_percent:
        verdict = "quasi-static"
    elif (low > 0 or high < 0) and (low > margin_percent or high < -margin_percent):
        verdict = "speed-dependent"
    else:
        verdict = "not shown"
    return {**out, "change_percent": float(change), "ci_low": float(low),
            "ci_high": float(high), "verdict": verdict}


def jobs(dirs: list[Path]) -> pd.DataFrame:
    """The finished jobs with a diametral test of the campaign directories, with their
    platen speed."""
    rows = []
    for d in dirs:
        for path in sorted(Path(d).glob(f"*/{RESULTS_FILE}")):
            res = json.loads(path.read_text())
            spec = json.loads((path.parent / SETUP_FILE).read_text())["spec"]
            test = spec["process"].get("strength")
            if res.get("status") != "ok" or not test or res.get("strength_peak_force") is None:
                continue
            rows.append({"job_id": path.parent.name, "psd": spec["psd_name"],
                         "law": spec["law"], "simulator": spec["simulator"],
                         "seed": spec["seed"], "platen_speed": float(test["platen_speed"]),
                         **{m: res.get(m) for m in METRICS}})
    return pd.DataFrame(rows)


def table(frame: pd.DataFrame, margin_percent: float = MARGIN_PERCENT) -> pd.DataFrame:
    """:func:`per_halving` of every metric per PSD, law and simulator."""
    rows = []
    for (psd, law, sim), g in frame.groupby(["psd", "law", "simulator"]):
        for metric, name in METRICS.items():
            if metric not in g:
                continue
            res = per_halving(g["platen_speed"].to_numpy(), pd.to_numeric(
                g[metric], errors="coerce").to_numpy(), margin_percent)
            rows.append({"psd": psd, "law": law, "simulator": sim, "metric": name, **res})
    return pd.DataFrame(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m comparison.measure.quasistatic",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("dirs", nargs="+", type=Path, help="campaign directories")
    parser.add_argument("--margin", type=float, default=MARGIN_PERCENT,
                        help="percent per halving (default %(default)s)")
    args = parser.parse_args(argv)
    frame = jobs(args.dirs)
    if frame.empty:
        print("no finished job with a diametral test")
        return 1
    speeds = frame.groupby("platen_speed").size()
    print("jobs per platen speed (m/s): "
          + ", ".join(f"{v:g}: {k}" for v, k in speeds.items()))
    print(table(frame, args.margin).to_string(index=False, float_format="%.3g"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
