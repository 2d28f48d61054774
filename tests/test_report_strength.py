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
    eq = S.strength_equivalence(ok).set_index("comparison")
    # the same numbers in both codes: equivalent; linear is 20 % above sjkr2: different
    assert eq.loc["YADE − LIGGGHTS"]["verdict"].tolist() == ["equivalent", "equivalent"]
    assert eq.loc["sjkr2 − linear in yade", "verdict"] == "different"
    html = S.strength_section(ok, tmp_path, tmp_path)
    assert "<h2>Compact strength</h2>" in html and S.FIGURE in html
    assert (tmp_path / S.FIGURE).is_file() and (tmp_path / "strength.csv").is_file()
    assert S.strength_section(ok.assign(tensile_strength=np.nan), tmp_path, tmp_path) == ""
