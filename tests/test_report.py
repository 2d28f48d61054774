"""Job table, TOST equivalence, the paper's findings and the HTML report.

These tests build campaign directories from prepared jobs with results written
by hand (the statistics are pure functions of the table); the real-simulator
campaign is tested in test_campaign.py.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest
from conftest import STUDY

from comparison import jobs as J
from comparison.aggregate import collect
from comparison.report import Margins, equivalence_table, ok_jobs, paper_findings, tost
from comparison.report import write_report as report
from comparison.study import load_study


def test_tost_verdicts():
    rng = np.random.default_rng(0)
    eq = tost(rng.normal(0.0, 0.1, 20), margin=1.0)
    assert eq["verdict"] == "equivalent" and eq["p_tost"] < 0.05
    assert eq["ci_low"] < eq["mean_diff"] < eq["ci_high"]
    diff = tost(rng.normal(5.0, 0.1, 20), margin=1.0)
    assert diff["verdict"] == "different"
    unsure = tost(np.array([0.0, 2.0, -1.5, 1.0]), margin=1.0)
    assert unsure["verdict"] == "inconclusive"
    single = tost(np.array([0.1]), margin=1.0)
    assert single["verdict"] == "inconclusive" and "fewer than 2" in single["note"]


def test_tost_ci_is_the_t_interval():
    from scipy import stats

    d = np.array([1.0, 2.0, 3.0, 4.0])
    res = tost(d, margin=10.0)
    half = stats.t.ppf(0.95, 3) * d.std(ddof=1) / 2.0
    assert res["ci_low"] == pytest.approx(2.5 - half)
    assert res["ci_high"] == pytest.approx(2.5 + half)


def fake_results(job, force, elim, porosity_final, wall=10.0):
    return {"status": "ok", "failure_reason": None, "job_id": job.job_id,
            "simulator": job.simulator, "simulator_version": "x", "law": job.law,
            "friction_cap": job.friction_cap, "max_punch_force": force,
            "max_punch_force_time": 0.2, "eliminated_contacts_percent": elim,
            "contacts_t1": 100, "contacts_t2": 100, "porosity_initial": 0.55,
            "porosity_final": porosity_final, "particles_lost": 0,
            "kinetic_energy_final": 0.0, "wall_time": wall, "n_steps": 1000,
            "steps_per_second": 100.0}


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """Setups 16/17, MP, three laws, both simulators, three seeds; one job failed, one missing."""
    out = tmp_path_factory.mktemp("campaign")
    study = load_study(STUDY)
    sel = J.select(J.expand(study), setup=[16, 17], psd=["MP"])
    rng = np.random.default_rng(1)
    base = {"sjkr": 2000.0, "sjkr2": 1500.0, "linear": 1520.0}
    elim = {"sjkr": 4.0, "sjkr2": 1.0, "linear": 0.8}
    for i, (job, d, _) in enumerate(J.prepare(sel, out)):
        if i == 0:
            continue  # missing
        if i == 1:
            (d / "results.json").write_text(json.dumps(
                {"status": "failed", "failure_reason": "LIGGGHTS crashed", "job_id": job.job_id}))
            continue
        force = base[job.law] * (1 + 0.002 * rng.standard_normal()) + job.seed
        (d / "results.json").write_text(json.dumps(fake_results(
            job, force, elim[job.law] + 0.05 * rng.standard_normal(), 0.12)))
        pd.DataFrame({"time": [0.1, 0.2], "stage": ["compaction"] * 2,
                      "punch_gap": [0.02, 0.008], "punch_force": [0.0, force]}).to_csv(
            d / "timeseries.csv", index=False)
    return out, sel


def test_collect_lists_every_job(campaign):
    out, sel = campaign
    df = collect(out)
    assert len(df) == len(sel)
    assert set(df["status"]) == {"ok", "failed", "missing"}
    assert (df["status"] == "failed").sum() == 1 and (df["status"] == "missing").sum() == 1
    assert df.loc[df["status"] == "failed", "failure_reason"].item() == "LIGGGHTS crashed"
    again = pd.read_csv(out / "results.csv")
    assert list(again.columns) == list(df.columns) and len(again) == len(df)


def test_equivalence_finds_the_papers_pairs(campaign):
    out, _ = campaign
    ok = ok_jobs(collect(out))
    eq = equivalence_table(ok, Margins())
    force = eq[eq["metric"] == "max_punch_force"].set_index(["model_a", "model_b"])
    assert force.loc[("linear/liggghts", "sjkr2/liggghts"), "verdict"] == "equivalent"
    assert force.loc[("linear/yade", "sjkr/yade"), "verdict"] == "different"
    assert force.loc[("sjkr/liggghts", "sjkr/yade"), "verdict"] == "equivalent"
    assert set(eq["verdict"]) <= {"equivalent", "different", "inconclusive"}
    assert (eq["n"] >= 4).all()


def test_paper_findings(campaign):
    out, _ = campaign
    found = {f.statement: f for f in paper_findings(ok_jobs(collect(out)))}
    assert found["SJKR2 and linear cohesion max forces differ by < 150 N"].verdict == "agree"
    assert found["SJKR max forces differ from the other laws by > 250 N"].verdict == "agree"
    elim = found["mean eliminated contacts > 3 % for SJKR and < 1.5 % for the others"]
    assert elim.verdict == "agree"
    assert found["max force order MP > UD > ND; cost order MP < ND < UD"].verdict == \
        "not testable"
    por = found["porosities of §3.4 (setup 16; within 2 points)"]
    assert por.verdict == "disagree" and "paper 54.5" in por.evidence


def test_report_folder_is_self_contained(campaign):
    out, _ = campaign
    path = report(out)
    html = path.read_text()
    refs = re.findall(r'(?:src|href)="([^"]+)"', html)
    assert refs, "the report references its figures"
    for ref in refs:
        assert not ref.startswith(("/", "http", "..")), ref
        assert (path.parent / ref).is_file(), ref
    assert "force_gap.png" in refs and "models_by_psd.png" in refs
    assert "effect_punch_speed.png" in refs  # setups 16 and 17: two punch speeds
    assert "effect_timestep.png" not in refs  # no timestep setups in this campaign
    assert "LIGGGHTS crashed" in html and "missing" in html
    assert "equivalent" in html and "different" in html


def test_report_on_an_empty_campaign(tmp_path):
    path = report(tmp_path)
    assert "No finished jobs" in path.read_text()


# ---------------------------------------------------------------- stability, dt convergence


@pytest.fixture(scope="module")
def timestep_campaign(tmp_path_factory):
    """Setups 1, 2, 4, 5, 6 (MP, linear, LIGGGHTS, seed 1): 5 and 6 unstable, 4 failed after
    going unstable; setup 6 rerun at dt/2 (converge.json), losing force; setup 1 rerun and
    converged."""
    from comparison import converge as C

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
                   peak_kinetic_energy_rotational=0.03 if unstable else 1e-5)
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
    from comparison.report import flagged_unstable, unstable_sentence

    out, ids = timestep_campaign
    ok = ok_jobs(collect(out))
    assert sorted(ok.loc[flagged_unstable(ok), "setup"]) == [5, 6]
    text = unstable_sentence(ok)
    assert text.startswith("2 of 4 finished jobs are flagged unstable")
    assert ids[5] in text and ids[6] in text and ids[1] not in text
    assert "below 12.0 mm" in text
    assert unstable_sentence(ok[ok["setup"] <= 2]).startswith("No finished job")
    legacy = pd.DataFrame({"status": ["ok"]})  # a table without the column
    assert not flagged_unstable(legacy).any()


def test_timestep_convergence_table_and_figure5_paragraph(timestep_campaign):
    from comparison.report import figure5_paragraph, timestep_convergence

    out, _ = timestep_campaign
    tc = timestep_convergence(collect(out), out).set_index("setup")
    assert list(tc.index) == [1, 2, 4, 5, 6]
    assert tc.loc[4, "status"] == "failed" and tc.loc[4, "stable"] == "unstable"
    assert tc.loc[6, "max force dt-converged"] == "not converged"
    assert tc.loc[6, "force change at dt/2"] == pytest.approx((2000.0 - 3860.0) / 3860.0)
    assert tc.loc[1, "max force dt-converged"] == "converged"
    assert tc.loc[1, "all metrics dt-converged"] == "converged"
    assert tc.loc[2, "max force dt-converged"] == "not measured"
    assert list(tc["stable"]) == ["stable", "stable", "unstable", "unstable", "unstable"]
    text = figure5_paragraph(tc.reset_index())
    assert ("3 of 5 of our timestep-setup jobs are flagged unstable (at 18.8, 23.5, 29.4 % "
            "Rayleigh). 1 failed outright (at 18.8 % Rayleigh") in text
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
