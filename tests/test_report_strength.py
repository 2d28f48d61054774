"""The report's "Compact strength" section on a hand-built campaign table."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from comparison.report import strength as S


def _campaign(tmp_path):
    rows = []
    for sim, law, seed in [(s, law, k) for s in ("yade", "liggghts")
                           for law in ("sjkr2", "linear") for k in (1, 2, 3)]:
        job = f"{sim}_{law}_{seed}"
        f = 100.0 * (1.0 + 0.01 * seed) * (1.2 if law == "linear" else 1.0)
        rows.append({"job_id": job, "setup": 17, "psd": "MP", "law": law, "simulator": sim,
                     "seed": seed, "strength_peak_force": f,
                     "tensile_strength": 2 * f / (np.pi * 0.02 * 0.01),
                     "strength_diameter": 0.02, "strength_thickness": 0.01,
                     "strength_contacts_broken_peak": 5, "strength_fragments": 2})
        d = tmp_path / job
        d.mkdir()
        x = np.linspace(0.0, 1e-3, 11)
        pd.DataFrame({"stage": ["strength"] * 11, "platen_displacement": x,
                      "platen_force": f * np.sin(np.pi * x / 1e-3)}).to_csv(
            d / "timeseries.csv", index=False)
    return pd.DataFrame(rows)


def test_strength_section(tmp_path):
    ok = _campaign(tmp_path)
    tab = S.strength_table(ok)
    assert len(tab) == 4 and set(tab["jobs"]) == {3}
    sj = tab[(tab["law"] == "sjkr2") & (tab["simulator"] == "yade")].iloc[0]
    expected = np.mean([2 * 100.0 * (1 + 0.01 * k) / (np.pi * 2e-4) for k in (1, 2, 3)])
    assert sj["σ_t mean (kPa)"] == pytest.approx(expected / 1e3)
    eq = S.strength_equivalence(ok)
    assert set(eq["metric"]) == {"σ_t"}  # no plateau force in this table
    eq = eq.set_index("comparison")
    # the same numbers in both codes: equivalent; linear is 20 % above sjkr2: different
    assert eq.loc["YADE − LIGGGHTS"]["verdict"].tolist() == ["equivalent", "equivalent"]
    assert eq.loc["sjkr2 − linear in yade", "verdict"] == "different"
    both = S.strength_equivalence(ok.assign(strength_plateau_force=0.8 * ok["strength_peak_force"]))
    plateau = both[both["metric"] == "plateau force"].set_index("comparison")
    assert set(plateau["unit"]) == {"N"} and len(plateau) == len(eq)
    assert plateau.loc["sjkr2 − linear in yade", "mean diff"] == pytest.approx(
        0.8 * -20.0 * np.mean([1.01, 1.02, 1.03]))
    html = S.strength_section(ok, tmp_path, tmp_path)
    assert "<h2>Compact strength</h2>" in html and S.FIGURE in html
    assert (tmp_path / S.FIGURE).is_file() and (tmp_path / "strength.csv").is_file()
    assert S.strength_section(ok.assign(tensile_strength=np.nan), tmp_path, tmp_path) == ""


def test_strength_against_a_nudged_spread(tmp_path):
    """A pair is judged against a code's nudged ensemble of σ_t: within at most
    SPREAD_SDS standard deviations of its mean, outside beyond; without an ensemble the
    section says how to measure one."""
    import json

    from comparison.diagnostics.spread import SPREAD_DIR, SPREAD_JSON
    from comparison.targets import SPREAD_SDS

    ok = _campaign(tmp_path)
    assert S.strength_spreads(ok, {}).empty
    assert "No nudged spread" in S.strength_section(ok, tmp_path, tmp_path)
    sigma = ok.set_index("job_id")["tensile_strength"]
    sd = 0.01 * sigma["liggghts_sjkr2_1"]
    ensembles = {
        # YADE's sjkr2 seed 1 is exactly LIGGGHTS's: 0 sd from a mean at its value
        "liggghts_sjkr2_1": {"tensile_strength": {"mean": sigma["liggghts_sjkr2_1"],
                                                  "sd": sd, "n": 5}},
        # an ensemble whose mean lies SPREAD_SDS + 1 sd below YADE's linear seed 2
        "liggghts_linear_2": {"tensile_strength": {
            "mean": sigma["yade_linear_2"] - (SPREAD_SDS + 1.0) * sd, "sd": sd, "n": 4}},
        # an ensemble without σ_t (a job without the test) judges nothing
        "yade_linear_3": {"max_punch_force": {"mean": 1.0, "sd": 0.1, "n": 3}},
    }
    got = S.strength_spreads(ok, ensembles).set_index(["law", "seed"])
    assert len(got) == 2
    assert got.loc[("sjkr2", 1), "verdict"] == "within"
    assert got.loc[("sjkr2", 1), "distance (sd)"] == pytest.approx(0.0)
    assert got.loc[("linear", 2), "verdict"] == "outside"
    assert got.loc[("linear", 2), "distance (sd)"] == pytest.approx(SPREAD_SDS + 1.0)
    assert got.loc[("linear", 2), "runs"] == 4 and got.loc[("linear", 2), "other code"] == "yade"
    for job, ens in ensembles.items():
        folder = tmp_path / SPREAD_DIR / job
        folder.mkdir(parents=True)
        (folder / SPREAD_JSON).write_text(json.dumps({"job_id": job, "metrics": ens}))
    html = S.strength_section(ok, tmp_path, tmp_path)
    assert "nudged ensemble" in html and (tmp_path / "strength_spread.csv").is_file()
    # the gallery's README carries the section from the tables and figures written
    from comparison.report.gallery import strength_markdown

    text = "\n".join(strength_markdown(tmp_path))
    assert text.startswith("## Compact strength")
    assert "| MP | sjkr2 | yade | 3 |" in text and "YADE − LIGGGHTS" in text
    assert "| 17 | MP | linear | 2 | liggghts | 4 |" in text and "outside" in text
    assert f"]({S.FIGURE})" in text
    assert strength_markdown(tmp_path / "elsewhere") == []
