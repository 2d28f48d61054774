"""``cohesion-study hold`` (:mod:`comparison.diagnostics.hold`): the predicted timestep
limit of a compacted bed against both codes.

Pure parts directly; then real runs on the small bed of tests/test_frozen.py (the tiny
study's 24 spheres compacted in LIGGGHTS to 3.2 mm, sjkr2), held at 0.9 and 1.1 times
its predicted limit: at rest below it in both codes, growing above it, both codes at
the same rate and near the predicted one.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from test_frozen import GAP, _jobs

from comparison import targets
from comparison.backends import RunOptions, run_job
from comparison.cli import main as cli
from comparison.diagnostics import hold as H


def test_growth_fit_takes_the_exponential_stretch() -> None:
    steps = np.arange(0, 400, 10)
    # round-off floor, then growth of the amplitude by 0.1 per step, then saturation
    energy = np.minimum(1e-30 * np.exp(2 * 0.1 * np.maximum(steps - 50, 0)), 1e-3)
    assert H.growth_fit(steps, energy) == pytest.approx(0.1, rel=1e-9)
    assert H.growth_fit(steps, np.full(len(steps), 1e-30)) is None  # nothing grows
    assert H.growth_fit(steps, 1e-20 * np.exp(-0.01 * steps)) is None  # decays
    assert H.growth_fit(steps[:2], energy[:2]) is None
    # a plateau that dips and peaks late does not enter the fit: only the first rise does
    longer = np.arange(0, 800, 10)
    noisy = np.minimum(1e-30 * np.exp(2 * 0.1 * np.maximum(longer - 50, 0)), 1e-3)
    noisy[-20::2] *= 1e-4  # the plateau (from step 370 on) dips ...
    noisy[-1] *= 2.0  # ... and peaks at the end
    assert H.growth_fit(longer, noisy) == pytest.approx(0.1, rel=1e-9)


def test_summary_says_whether_the_spin_grew() -> None:
    steps = np.arange(0, 400, 10)
    grow = pd.DataFrame({"step": steps, "kinetic_energy_translational": 1e-9,
                         "kinetic_energy_rotational": np.minimum(
                             1e-30 * np.exp(0.4 * steps), 1e-4)})
    s = H.summary(grow)
    assert s["grew"] and s["saturation"] == pytest.approx(1e-4)
    assert s["growth_per_step"] == pytest.approx(0.2, rel=1e-9)
    rest = grow.assign(kinetic_energy_rotational=1e-30 * np.exp(-0.01 * steps))
    r = H.summary(rest)
    assert not r["grew"] and r["growth_per_step"] is None
    # round-off near zero jumps by orders of magnitude without growing
    noise = grow.assign(kinetic_energy_rotational=np.where(steps % 40 == 0, 1e-60, 1e-45))
    assert not H.summary(noise)["grew"]
    assert r["rotational_end"] < r["rotational_start"]


def test_bad_input_exits_2(tmp_path, capsys):
    job = str(_jobs(tmp_path)["sjkr2"])  # prepared, not run: no snapshot
    assert cli(["hold", job, "--gap", "0.005", "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "no snapshot at gap 0.005 m" in err and "0.0032 m (max_compaction)" in err
    assert cli(["hold", job, "--gap", str(GAP), "--out", str(tmp_path / "b")]) == 2
    assert "snapshot_max_compaction.csv" in capsys.readouterr().err
    apart = tmp_path / "apart.csv"  # two spheres far apart: nothing limits the timestep
    apart.write_text("id,radius,density,material,x,y,z,vx,vy,vz,wx,wy,wz\n"
                     "1,0.00105,3000,material1,0,0,0.0015,0,0,0,0,0,0\n"
                     "2,0.00105,3000,material1,0.0025,0,0.0015,0,0,0,0,0,0\n")
    args = ["hold", job, "--gap", str(GAP), "--state", str(apart), "--out", str(tmp_path / "c")]
    assert cli(args) == 2
    assert "nothing limits the timestep" in capsys.readouterr().err
    args = ["hold", job, "--gap", str(GAP), "--steps", "5", "--out", str(tmp_path / "d")]
    assert cli(args) == 2
    assert "--steps" in capsys.readouterr().err
    assert not any((tmp_path / d / H.HOLD_JSON).exists() for d in "abcd")


@pytest.fixture(scope="module")
def compacted(tmp_path_factory) -> str:
    """The small bed's sjkr2 LIGGGHTS job, run: its max_compaction snapshot at GAP."""
    job = _jobs(tmp_path_factory.mktemp("hold_runs"))["sjkr2"]
    res = run_job(job, RunOptions())
    assert res["status"] == "ok", res.get("failure_reason")
    return str(job)


@pytest.fixture(scope="module")
def held(compacted, tmp_path_factory) -> dict[float, dict]:
    """hold at 0.9 and 1.1 x the predicted limit (the first through the command line)."""
    out = {}
    for ratio in (0.9, 1.1):
        target = tmp_path_factory.mktemp(f"hold_{ratio:g}")
        args = ["hold", compacted, "--gap", str(GAP), "--ratio", str(ratio), "--steps",
                "1000", "--rest-steps", "3000", "--out", str(target)]
        code = cli(args)
        out[ratio] = json.loads((target / H.HOLD_JSON).read_text())
        out[ratio]["_exit"] = code
        out[ratio]["_csv"] = pd.read_csv(target / H.HOLD_CSV)
    return out


@pytest.mark.yade
@pytest.mark.liggghts
def test_below_the_limit_both_codes_stay_at_rest(held):
    r = held[0.9]
    assert r["_exit"] == 0 and r["passed"]
    assert 0.85 < r["predicted"]["ratio"] < 0.95 and not r["predicted"]["grows"]
    for code in ("liggghts", "yade"):
        c = r[code]
        assert not c["grew"], (code, c)
        assert c["rotational_peak"] < 1e-20, (code, c)  # round-off: the bed is at rest
    assert set(r["_csv"]["code"]) == {"liggghts", "yade"}


@pytest.mark.yade
@pytest.mark.liggghts
def test_above_the_limit_both_codes_grow_at_the_same_rate(held):
    r = held[1.1]
    assert r["_exit"] == 0 and r["passed"], json.dumps(r["checks"])
    assert 1.05 < r["predicted"]["ratio"] < 1.15 and r["predicted"]["grows"]
    rates = [r[code]["growth_per_step"] for code in ("liggghts", "yade")]
    assert all(c["grew"] for c in (r["liggghts"], r["yade"]))
    # the linear dynamics are the same in both codes: the same growth per step ...
    assert rates[0] == pytest.approx(rates[1], rel=0.05), rates
    # ... near the linear model's (measured: 0.27 against 0.20 predicted)
    predicted = r["predicted"]["growth_per_step"]
    factor = targets.HOLD["rate_factor"]
    assert predicted / factor <= min(rates) <= max(rates) <= predicted * factor
    # and it saturates at the same level, both energies taken at the full step (YADE's
    # half-step spins of a mode that flips sign every step read ~20x more)
    sat = [r[code]["saturation"] for code in ("liggghts", "yade")]
    assert sat[0] == pytest.approx(sat[1], rel=0.5), sat
