"""The report's stability pieces: unstable jobs, dt convergence of setups 1-6, Figure 5.

Campaign directories from prepared jobs with results (and converge.json) written by hand,
as in test_report.py.
"""

from __future__ import annotations

import json

import pandas as pd
import pytest
from conftest import STUDY
from test_report import fake_results

from comparison import jobs as J
from comparison.campaigns.aggregate import job_table
from comparison.config.study import load_study
from comparison.report import write_report as report
from comparison.report.data import ok_jobs

#: dt over the bed's timestep limit at maximum compaction, per setup of the fixture.
RATIO = {1: 0.6, 2: 0.8, 5: 1.2, 6: 1.5}


@pytest.fixture(scope="module")
def timestep_campaign(tmp_path_factory):
    """Setups 1, 2, 4, 5, 6 (MP, linear, LIGGGHTS, seed 1): 5 and 6 unstable, 4 failed after
    going unstable; setup 6 rerun at dt/2 (converge.json), losing force; setup 1 rerun and
    converged."""
    from comparison.diagnostics import converge as C

    out = tmp_path_factory.mktemp("timestep")
    study = load_study(STUDY)
    sel = J.select(J.expand(study), setup=[1, 2, 4, 5, 6], psd=["MP"], law=["linear"],
                   simulator=["liggghts"], seed=[1])
    force = {1: 3860.0, 2: 3850.0, 5: 2600.0, 6: 2000.0}
    ids = {}
    for job, d, _ in J.prepare(sel, out):
        ids[job.setup.id] = job.job_id
        if job.setup.id == 4:
            (d / "results.json").write_text(json.dumps({
                "status": "failed", "failure_reason": "3 particles escaped the die",
                "job_id": job.job_id, "stable": False, "instability_gap": 0.015}))
            continue
        res = fake_results(job, force[job.setup.id], 1.0, 0.2)
        unstable = job.setup.id >= 5
        res.update(stable=not unstable, instability_gap=0.012 if unstable else None,
                   peak_kinetic_energy=0.05 if unstable else 1e-4,
                   peak_kinetic_energy_rotational=0.03 if unstable else 1e-5,
                   timestep_limit_ratio=RATIO[job.setup.id], timestep_limit=1e-6)
        (d / "results.json").write_text(json.dumps(res))
        if job.setup.id in (1, 6):
            fine = {**res, "max_punch_force": 3860.0 if job.setup.id == 6 else 3861.0,
                    "stable": True, "instability_gap": None, "peak_kinetic_energy": 1e-4,
                    "peak_kinetic_energy_rotational": 1e-5}
            rec = {"job_id": job.job_id, "metrics": C.table([res, fine]),
                   "levels": [{"factor": 1}, {"factor": 2}]}
            rec["converged"] = all(m["verdict"] != "not converged" for m in rec["metrics"])
            (out / C.CONVERGE_DIR / job.job_id).mkdir(parents=True)
            (out / C.CONVERGE_DIR / job.job_id / C.CONVERGE_JSON).write_text(json.dumps(rec))
    return out, ids


def test_unstable_jobs_are_listed(timestep_campaign):
    from comparison.report.stability import flagged_unstable, unstable_sentence

    out, ids = timestep_campaign
    ok = ok_jobs(job_table(out))
    assert sorted(ok.loc[flagged_unstable(ok), "setup"]) == [5, 6]
    text = unstable_sentence(ok)
    assert text.startswith("2 of 4 finished jobs are flagged unstable")
    assert ids[5] in text and ids[6] in text and ids[1] not in text
    assert "below 12.0 mm" in text
    assert unstable_sentence(ok[ok["setup"] <= 2]).startswith("No finished job")
    legacy = pd.DataFrame({"status": ["ok"]})  # a table without the column
    assert not flagged_unstable(legacy).any()


def test_jobs_beyond_their_timestep_limit_are_listed(timestep_campaign):
    from comparison.report.stability import beyond_limit, limit_sentence, unstable_sentence

    out, _ = timestep_campaign
    ok = ok_jobs(job_table(out))
    assert sorted(ok.loc[beyond_limit(ok), "setup"]) == [5, 6]
    text = limit_sentence(ok)
    assert text.startswith("2 of 4 finished jobs ran beyond their bed's timestep limit")
    assert "setup 5 (1 job, dt / limit 1.20–1.20); setup 6 (1 job, dt / limit 1.50–1.50)" in text
    assert text in unstable_sentence(ok)
    below = limit_sentence(ok[ok["setup"] <= 2])
    assert below.startswith("Every one of the 2 finished jobs") and "0.80" in below
    legacy = pd.DataFrame({"status": ["ok"]})
    assert limit_sentence(legacy) == "" and not beyond_limit(legacy).any()
    unmeasured = ok.assign(timestep_limit_ratio=None)
    assert limit_sentence(unmeasured) == ""


def test_timestep_convergence_table_and_figure5_paragraph(timestep_campaign):
    from comparison.report.stability import figure5_paragraph, timestep_convergence

    out, _ = timestep_campaign
    tc = timestep_convergence(job_table(out), out).set_index("setup")
    assert list(tc.index) == [1, 2, 4, 5, 6]
    assert tc.loc[4, "status"] == "failed" and tc.loc[4, "stable"] == "unstable"
    assert tc.loc[6, "max force dt-converged"] == "not converged"
    assert tc.loc[6, "force change at dt/2"] == pytest.approx((2000.0 - 3860.0) / 3860.0)
    assert tc.loc[1, "max force dt-converged"] == "converged"
    assert tc.loc[1, "all metrics dt-converged"] == "converged"
    assert tc.loc[2, "max force dt-converged"] == "not measured"
    assert list(tc["stable"]) == ["stable", "stable", "unstable", "unstable", "unstable"]
    assert tc.loc[5, "dt / limit"] == 1.2 and pd.isna(tc.loc[4, "dt / limit"])
    text = figure5_paragraph(tc.reset_index())
    assert ("2 of the 4 with a measured timestep limit ran beyond their bed's limit at "
            "maximum compaction (setups 5, 6; dt / limit 0.60–1.50)") in text
    assert ("3 of 5 of our timestep-setup jobs are flagged unstable (at 18.8, 23.5, 29.4 % "
            "Rayleigh). 2 of the 4") in text
    assert "spin modes. 1 failed outright (at 18.8 % Rayleigh" in text
    assert "Of 2 jobs rerun at dt/2, 1 has a max force that is not dt-converged" in text
    assert "stable jobs: 3850–3860 N; of the unstable ones: 2000–2600 N" in text
    assert "numerical artifact of the instability" in text
    stable_only = tc.loc[[1]].reset_index()
    assert "would not be explained by instability" in figure5_paragraph(stable_only)
    assert "Not testable here" in figure5_paragraph(tc.iloc[:0])
    unmeasured = tc.loc[[2]].reset_index()
    assert "not measured; run `cohesion-study converge" in figure5_paragraph(unmeasured)


def test_report_marks_unstable_jobs_and_dt_convergence(timestep_campaign):
    out, _ = timestep_campaign
    page = report(out).read_text()
    assert "Stability and timestep convergence (setups 1–6)" in page
    assert "2 of 4 finished jobs are flagged unstable" in page
    assert "numerical artifact of the instability" in page
    assert "unstable jobs" in page  # the per-setup summary column
    assert page.count("not measured") >= 2  # setups 2 and 5


def test_report_shows_the_spread_of_a_job(timestep_campaign):
    from comparison.diagnostics import spread as S
    from comparison.report.spread import spread_section, spread_table

    out, ids = timestep_campaign
    assert spread_table(out).empty and "No spread measured" in spread_section(spread_table(out))
    rec = {"job_id": ids[1], "simulator": "liggghts", "law": "linear", "finished": 4,
           "metrics": {m: {"mean": 3.5, "sd": 0.25} for m in S.METRICS},
           "against": {"job_id": "other", "simulator": "yade", "law": "linear",
                       "metrics": {"max_punch_force": {"difference": 12.0, "within": True},
                                   "eliminated_contacts_percent": {"difference": 0.75,
                                                                   "within": False},
                                   "porosity_final": {"difference": -0.001, "within": True}}}}
    folder = out / S.SPREAD_DIR / ids[1]
    folder.mkdir(parents=True)
    (folder / S.SPREAD_JSON).write_text(json.dumps(rec))
    try:
        row = spread_table(out).iloc[0]
        assert row["runs"] == 4 and row["max force (N) mean"] == 3.5
        assert row["eliminated contacts (%): against − mean"] == 0.75
        assert not row["eliminated contacts (%): within"]
        assert row["max force (N): within"]
        page = report(out).read_text()
        assert "Jobs against themselves (cohesion-study spread)" in page
        assert "other (linear/yade)" in page and "spread.csv" in page
        assert (out / "report" / "spread.csv").is_file()
    finally:
        (folder / S.SPREAD_JSON).unlink()
        folder.rmdir()
        (out / S.SPREAD_DIR).rmdir()
