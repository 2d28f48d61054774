"""Job table, TOST equivalence, the paper's findings and the HTML report.

These tests build campaign directories from prepared jobs with results written
by hand (the statistics are pure functions of the table); the real-simulator
campaign is tested in test_campaign.py.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pandas as pd
import pytest
from conftest import STUDY

from comparison import jobs as J
from comparison.campaigns.aggregate import job_table
from comparison.config.sections import Margins
from comparison.config.study import load_study
from comparison.report import write_report as report
from comparison.report.data import ok_jobs
from comparison.report.findings import paper_findings
from comparison.report.stats import equivalence_table, tost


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


def test_tost_by_hand():
    # d = 1, 2, 3: mean 2, s.d. 1, n 3, s.e. 1/sqrt(3). With 2 degrees of freedom Student's
    # t has closed forms: P(T > t) = (1 - t / sqrt(t^2 + 2)) / 2, so the 95 % quantile
    # solves t / sqrt(t^2 + 2) = 0.9: t^2 = 1.62 / 0.19, and the half-width of the 90 % CI
    # is sqrt(162/19) / sqrt(3) = sqrt(54/19) = 1.68585.
    d = np.array([1.0, 2.0, 3.0])
    half = math.sqrt(54.0 / 19.0)
    res = tost(d, margin=5.0)
    assert res["n"] == 3 and res["mean_diff"] == 2.0
    assert res["ci_low"] == pytest.approx(2.0 - half, rel=1e-12)
    assert res["ci_high"] == pytest.approx(2.0 + half, rel=1e-12)
    # the two one-sided tests: t_low = (2 + 5) sqrt(3) = sqrt(147), t_up = (2 - 5) sqrt(3)
    # = -sqrt(27); p_low = (1 - sqrt(147/149)) / 2 = 0.00337, p_up = (1 - sqrt(27/29)) / 2
    # = 0.01755; TOST p = the larger
    p_up = (1.0 - math.sqrt(27.0 / 29.0)) / 2.0
    assert p_up == pytest.approx(0.017549, abs=1e-6)
    assert res["p_tost"] == pytest.approx(p_up, rel=1e-9)
    assert res["verdict"] == "equivalent"
    # shifted by 6: the CI [6.31, 9.69] lies above +5: different; p = 1 - p_up
    far = tost(d + 6.0, margin=5.0)
    assert far["verdict"] == "different"
    assert far["p_tost"] == pytest.approx(1.0 - p_up, rel=1e-9)
    # scipy's arithmetic agrees with the closed form
    from scipy import stats

    assert stats.t.ppf(0.95, 2) == pytest.approx(math.sqrt(162.0 / 19.0), rel=1e-12)
    assert stats.t.sf(math.sqrt(27.0), 2) == pytest.approx(p_up, rel=1e-12)


def test_tost_zero_variance():
    inside = tost(np.full(3, 0.5), margin=1.0)
    assert (inside["ci_low"], inside["ci_high"]) == (0.5, 0.5)
    assert inside["p_tost"] == 0.0 and inside["verdict"] == "equivalent"
    outside = tost(np.full(3, -2.0), margin=1.0)
    assert outside["p_tost"] == 1.0 and outside["verdict"] == "different"
    # every difference exactly on the margin: the interval [1, 1] is neither inside (-1, 1)
    # nor outside [-1, 1]; t = 0 for any s.d. > 0, so the p-value's limit is 1/2
    for m in (1.0, -1.0):
        edge = tost(np.full(4, m), margin=1.0)
        assert edge["verdict"] == "inconclusive" and edge["p_tost"] == 0.5


def test_tost_interval_exactly_on_the_margin():
    d = np.array([1.0, 2.0, 3.0])
    hi = tost(d, margin=100.0)["ci_high"]  # 2 + sqrt(54/19)
    assert hi == pytest.approx(2.0 + math.sqrt(54.0 / 19.0), rel=1e-12)
    on = tost(d, margin=hi)
    # the upper bound on +margin: not inside (-m, m), so not equivalent, and the TOST
    # p-value is exactly alpha = 0.05 (the CI bound is where p crosses alpha)
    assert on["verdict"] == "inconclusive"
    assert on["p_tost"] == pytest.approx(0.05, rel=1e-9)
    wider = tost(d, margin=hi * (1 + 1e-9))
    assert wider["verdict"] == "equivalent" and wider["p_tost"] < 0.05
    narrower = tost(d, margin=hi * (1 - 1e-9))
    assert narrower["verdict"] == "inconclusive" and narrower["p_tost"] > 0.05
    # the lower bound on -margin, mirrored
    low = tost(-d, margin=hi)
    assert low["ci_low"] == -hi and low["verdict"] == "inconclusive"
    # the lower bound exactly on +margin: the CI touches [-m, m], so not "different"
    lo = tost(d, margin=100.0)["ci_low"]  # 2 - sqrt(54/19) = 0.314
    touching = tost(d, margin=lo)
    assert touching["verdict"] == "inconclusive"
    assert tost(d, margin=lo * (1 - 1e-9))["verdict"] == "different"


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
    df = job_table(out)
    assert len(df) == len(sel)
    assert set(df["status"]) == {"ok", "failed", "missing"}
    assert (df["status"] == "failed").sum() == 1 and (df["status"] == "missing").sum() == 1
    assert df.loc[df["status"] == "failed", "failure_reason"].item() == "LIGGGHTS crashed"
    again = pd.read_csv(out / "results.csv")
    assert list(again.columns) == list(df.columns) and len(again) == len(df)


def test_equivalence_finds_the_papers_pairs(campaign):
    out, _ = campaign
    ok = ok_jobs(job_table(out))
    eq = equivalence_table(ok, Margins())
    force = eq[eq["metric"] == "max_punch_force"].set_index(["model_a", "model_b"])
    assert force.loc[("linear/liggghts", "sjkr2/liggghts"), "verdict"] == "equivalent"
    assert force.loc[("linear/yade", "sjkr/yade"), "verdict"] == "different"
    assert force.loc[("sjkr/liggghts", "sjkr/yade"), "verdict"] == "equivalent"
    assert set(eq["verdict"]) <= {"equivalent", "different", "inconclusive"}
    assert (eq["n"] >= 4).all()


def test_paper_findings(campaign):
    out, _ = campaign
    found = {(f.statement, f.simulator): f for f in paper_findings(ok_jobs(job_table(out)))}
    for sim in ("liggghts", "yade"):
        assert found[("Fig. 8a: SJKR2 and linear max forces differ by < 150 N", sim)].verdict \
            == "agree"
        assert found[("Fig. 8a: SJKR's max force exceeds the others' by > 250 N", sim)]\
            .verdict == "agree"
        elim = found[("Fig. 8b: mean eliminated contacts > 3 % for SJKR, < 1.5 % for SJKR2 "
                      "and linear", sim)]
        assert elim.verdict == "agree" and elim.evidence.startswith("MP: sjkr ")
        assert found[("§3.4: max force MP > UD > ND", sim)].verdict == "not testable"
        assert "needs the MP, UD and ND" in found[("§3.4: cost MP < ND < UD", sim)].evidence
        por = found[("§3.4: porosity 54.5 → 44.7 % (MP; setup 16), some definition within 2 "
                     "points", sim)]
        assert por.verdict == "disagree" and por.evidence.startswith("setup 16")
        speed = found[("Fig. 7a: no relationship between punch speed and max force", sim)]
        assert speed.verdict == "not testable"  # two speeds only (setups 16, 17)
        five_a = ("Fig. 5a: max force flat at small timesteps, falling from ~15 % Rayleigh on",
                  sim)
        assert found[five_a].verdict == "not testable"
    pairing = [f for f in found.values() if "the paper's pairing" in f.statement]
    assert {f.simulator for f in pairing} == {"sjkr2/liggghts vs linear/yade",
                                              "sjkr2/yade vs linear/liggghts"}
    assert all(f.verdict == "agree" for f in pairing)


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


def _parity_frame(rows):
    cols = ["creation", "setup", "psd", "law", "seed", "simulator", "max_punch_force",
            "eliminated_contacts_percent", "porosity_final"]
    return pd.DataFrame(rows, columns=cols)


def test_cross_simulator_differences_by_hand():
    from comparison.report.parity import cross_simulator, settling_effect

    ok = _parity_frame([
        ("shared", 17, "MP", "linear", 1, "liggghts", 4000.0, -1.0, 22.0),
        ("shared", 17, "MP", "linear", 1, "yade", 4060.0, -0.6, 22.4),  # +1.5 %, ok
        ("shared", 17, "MP", "sjkr", 1, "liggghts", 4000.0, -3.0, 21.0),
        ("shared", 17, "MP", "sjkr", 1, "yade", 4100.0, -3.0, 21.0),  # +2.5 %: outside
        ("shared", 17, "MP", "sjkr2", 1, "liggghts", 4000.0, -2.0, 21.0),
        ("shared", 17, "MP", "sjkr2", 1, "yade", 4000.0, -2.0, 21.6),  # 0.6 points
        ("per-simulator", 17, "MP", "linear", 1, "liggghts", 4000.0, -1.0, 22.0),
        ("per-simulator", 17, "MP", "linear", 1, "yade", 3600.0, -2.0, 22.0),  # -10 %
        ("per-simulator", 16, "MP", "linear", 1, "yade", 3600.0, -2.0, 22.0),  # unmatched
    ])  # fmt: skip
    cross = cross_simulator(ok)
    assert len(cross) == 4
    lin = cross[(cross["law"] == "linear") & (cross["creation"] == "shared")].iloc[0]
    assert lin["d_max_punch_force"] == pytest.approx(1.5)
    assert lin["d_eliminated_contacts_percent"] == pytest.approx(0.4)
    assert lin["d_porosity_final"] == pytest.approx(0.4)
    assert lin["parity"] == "ok"
    verdicts = dict(zip(cross["creation"] + "/" + cross["law"], cross["parity"], strict=True))
    assert verdicts == {"shared/linear": "ok", "shared/sjkr": "outside",
                        "shared/sjkr2": "outside", "per-simulator/linear": "outside"}
    effect = settling_effect(cross)
    assert len(effect) == 1  # linear is the only law under both protocols
    assert effect.iloc[0]["d_max_punch_force_settling"] == pytest.approx(-11.5)
    assert effect.iloc[0]["d_eliminated_contacts_percent_settling"] == pytest.approx(-1.4)


def test_cross_simulator_needs_both_simulators():
    from comparison.report.parity import cross_simulator, settling_effect

    ok = _parity_frame([("shared", 17, "MP", "linear", 1, "yade", 1.0, 0.0, 20.0)])
    assert cross_simulator(ok).empty
    assert settling_effect(cross_simulator(ok)).empty


def _porosity_jobs(nominal_final: float = 11.24) -> pd.DataFrame:
    """Two MP jobs of two models, porosities in percent as ok_jobs leaves them."""
    v = 556 * 4.0 / 3.0 * math.pi * 1.05e-3**3  # 2696.07 mm^3
    area = 379.676e-6  # the 74-gon's, mm^2 -> m^2
    base = {"psd": "MP", "n_particles": 556, "solid_volume": v, "cross_section_area": area,
            "porosity_initial": 60.0, "porosity_nominal_initial": 59.9,
            "porosity_final": 22.0, "porosity_nominal_final": nominal_final,
            "porosity_nominal_retraction": 55.6, "porosity_compact": 46.0,
            "porosity_nominal_compact": 45.9, "porosity_factory": 65.7,
            "compact_height": 0.014, "compact_radius": 0.0115}
    rows = [{**base, "model": "linear/yade", "porosity_compact": 45.0},
            {**base, "model": "sjkr/liggghts", "porosity_compact": 47.0}]
    return pd.DataFrame(rows)


def test_porosity_table_puts_each_definition_next_to_the_paper():
    from comparison.report.porosity import POROSITIES, porosity_table

    t = porosity_table(_porosity_jobs()).set_index("definition")
    assert set(t.index) == set(POROSITIES) - {"porosity_compact_in_die"}  # no such column
    row = t.loc["porosity_compact"]
    assert (row["linear/yade"], row["sjkr/liggghts"], row["all models"]) == (45.0, 47.0, 46.0)
    assert row["paper"] == 44.7 and row["ours − paper"] == pytest.approx(1.3)
    assert t.loc["porosity_initial", "paper"] == 54.5  # before compaction: the initial number
    assert t.loc["porosity_factory", "paper"] == 54.5
    assert t.loc["porosity_nominal_retraction", "paper"] == 44.7


def test_porosity_arithmetic_by_hand():
    from comparison.report.porosity import porosity_arithmetic, porosity_table

    ok = _porosity_jobs()
    (text,) = porosity_arithmetic(ok, porosity_table(ok))
    # 2696.07 mm^3 in 379.676 mm^2 at porosity p is a bed 2696.07 / 379.676 / (1 - p) high:
    # 7.1010 / 0.455 = 15.61 mm (54.5 %), 7.1010 / 0.553 = 12.84 mm (44.7 %), ratio 1.215
    assert "beds 15.6 mm and 12.8 mm high (ratio 1.215)" in text
    # summed volume at 8 mm 88.76 %: 44.7 % needs overlaps of 1 - 55.3 / 88.76 = 37.7 %;
    # measured 1 - 78.0 / 88.76 = 12.1 %
    assert "88.8 % of the cavity" in text and "take 38 % of the spheres' volume" in text
    assert "we measure 12.1 %" in text
    # the poured bed: 7.1010 / (1 - 0.599) = 17.7 mm; the compact 14.0 mm x 11.50 mm
    assert "the poured bed is 17.7–17.7 mm high" in text
    assert "14.0–14.0 mm high with a radius of 11.50–11.50 mm" in text
    # initial: porosity_initial 60.0 and nominal 59.9 -> nominal closest, 5.4 points off
    assert "Closest to the paper's initial 54.5 %: porosity_nominal_initial" in text
    assert "(+5.4 points): no definition fits" in text
    # final: the compact's 46.0 % is 1.3 points from 44.7: it fits
    assert "Closest to the paper's final 44.7 %: porosity_nominal_compact" in text
    assert "(+1.2 points): it fits (within 2 points)" in text


def test_report_has_the_porosity_section(campaign):
    out, _ = campaign
    html = report(out).read_text()
    assert "Porosity, every definition, next to the paper" in html
    assert "porosity_final" in html and "44.7" in html


def test_after_removal_starts_at_matrix_removal():
    from comparison.report.figures import after_removal

    ts = pd.DataFrame({"time": [0.148, 0.149, 0.15, 0.151, 0.2],
                       "n_contacts": [5, 6, 7, 8, 9]})
    setup = {"derived": {"matrix_removal_time": 0.15000000000000002},
             "spec": {"process": {"contact_times": [0.01, 0.05]}}}
    sel, times = after_removal(ts, setup)
    assert sel["n_contacts"].tolist() == [7, 8, 9]  # 0.15 is removal within round-off
    assert sel["t_after"].to_numpy() == pytest.approx([0.0, 0.001, 0.05], abs=1e-12)
    assert times == [0.01, 0.05]


def test_report_draws_contacts_after_removal_when_recorded(tmp_path):
    from comparison.report.figures import figure_after_removal

    study = load_study(STUDY)
    sel = J.select(J.expand(study), setup=[17], psd=["MP"], seed=[1], law=["linear"])
    rows = []
    for job, d, _ in J.prepare(sel, tmp_path):
        setup = json.loads((d / "setup.json").read_text())
        removal = setup["derived"]["matrix_removal_time"]  # no settling record: as planned
        t = np.arange(0.0, removal + 0.0505, 0.001)
        pd.DataFrame({"time": t, "n_contacts": 1000 + (t > removal), "bed_top": 0.014,
                      "kinetic_energy": 1e-6 + t}).to_csv(d / "timeseries.csv", index=False)
        rows.append({"job_id": job.job_id, "setup": 17, "psd": "MP", "seed": 1,
                     "creation": None, "model": f"linear/{job.simulator}"})
    ok = pd.DataFrame(rows)
    assert figure_after_removal(ok, tmp_path, tmp_path / "a.png")
    assert (tmp_path / "a.png").stat().st_size > 1000
    # a series without the columns (measured before they were recorded): nothing drawn
    for r in rows:
        ts = pd.read_csv(tmp_path / r["job_id"] / "timeseries.csv")
        ts.drop(columns="n_contacts").to_csv(tmp_path / r["job_id"] / "timeseries.csv")
    assert not figure_after_removal(ok, tmp_path, tmp_path / "b.png")


def test_gallery_copies_the_report_and_writes_its_provenance(campaign, tmp_path):
    from comparison.campaigns.campaign import record_campaign
    from comparison.report.gallery import markdown_table, write_gallery

    out, _ = campaign
    record_campaign(out, STUDY, load_study(STUDY))
    dest = tmp_path / "gallery"
    readme = write_gallery(out, dest, "cohesion-study report X --gallery Y").read_text()
    assert "`cohesion-study report X --gallery Y`" in readme
    assert "the campaign: `cohesion-study" in readme and "cores" in readme
    assert "| git commit |" in readme and "### (a) Is each law the same in both codes?" in readme
    for name in re.findall(r"\]\(([^)]+)\)", readme):  # every link and image is there
        assert (dest / name).is_file(), name
    assert (dest / "index.html").is_file() and (dest / "findings.csv").is_file()
    assert "Fig. 8a" in (dest / "findings.csv").read_text()
    table = markdown_table(pd.DataFrame({"a": [1.5, math.nan], "b": ["x|y", "z"]}),
                           {"a": "{:.2f}"})
    assert table.splitlines() == ["| a | b |", "|---|---|", "| 1.50 | x\\|y |", "| – | z |"]


def _demo_pairs() -> pd.DataFrame:
    """The demo's sjkr pairs (setup 17, MP, shared bed, seeds 1 and 2), percent porosity:
    each outside the 0.5-point contacts target, as a single pair."""
    rows = [("shared", 17, "MP", "sjkr", 1, "liggghts", 4130.0, -13.92, 22.28),
            ("shared", 17, "MP", "sjkr", 1, "yade", 4169.0, -12.25, 22.09),
            ("shared", 17, "MP", "sjkr", 2, "liggghts", 4145.0, -12.28, 22.09),
            ("shared", 17, "MP", "sjkr", 2, "yade", 4220.0, -11.74, 22.20)]
    ok = _parity_frame(rows)
    ok["job_id"] = ["lig1", "yade1", "lig2", "yade2"]
    return ok


#: The 7-run LIGGGHTS ensemble of seed 1 (spread.json's units: porosity as a fraction),
#: as report.spread.spread_ensembles hands it on (porosity in percent).
_ENSEMBLE = {"max_punch_force": {"mean": 4149.0, "sd": 30.0, "n": 7},
             "eliminated_contacts_percent": {"mean": -12.41, "sd": 1.03, "n": 7},
             "porosity_final": {"mean": 22.20, "sd": 0.06, "n": 7}}


def test_a_single_pair_cannot_decide_and_the_cell_says_how_to():
    from comparison.report.parity import cross_simulator, parity_by_law

    cross = cross_simulator(_demo_pairs())
    assert list(cross["parity"]) == ["outside", "outside"]  # each pair alone misses a target
    cell = parity_by_law(cross, "out/demo")["sjkr"]
    assert "0 of 2" not in cell and "a single pair cannot decide" in cell
    assert ("cohesion-study spread out/demo/lig1 --runs 6 --against out/demo/yade1" in cell)
    assert cell.endswith("force +0.9 to +1.8 %")


def test_pairs_with_a_spread_are_judged_against_it():
    from comparison.report.parity import cross_simulator, judge_spreads, parity_by_law

    cross = judge_spreads(cross_simulator(_demo_pairs()), {"lig1": _ENSEMBLE})
    one, two = cross.iloc[0], cross.iloc[1]
    assert one["spread"] == "within" and one["spread_of"] == "liggghts"
    assert one["spread_runs"] == 7
    assert one["sd_max_punch_force"] == pytest.approx((4169 - 4149) / 30)
    assert two["spread"] is None  # seed 2 has no spread
    cell = parity_by_law(cross, "out/demo")["sjkr"]
    assert cell.startswith("1 of 1 pairs within 3 s.d. of their spread; 1 pair without a "
                           "spread: a single pair cannot decide")
    assert "out/demo/lig2 --runs 6 --against out/demo/yade2" in cell
    # a YADE job far outside the ensemble is a miss
    far = {**_ENSEMBLE, "eliminated_contacts_percent": {"mean": -16.0, "sd": 0.5, "n": 7}}
    cross = judge_spreads(cross_simulator(_demo_pairs()), {"lig1": far})
    assert cross.iloc[0]["spread"] == "outside"
    assert parity_by_law(cross)["sjkr"].startswith("0 of 1 pairs within 3 s.d.")


def test_an_ensemble_of_the_yade_job_serves_too():
    from comparison.report.parity import cross_simulator, judge_spreads

    ens = {"max_punch_force": {"mean": 4160.0, "sd": 20.0, "n": 5},
           "eliminated_contacts_percent": {"mean": -12.5, "sd": 0.8, "n": 5},
           "porosity_final": {"mean": 22.2, "sd": 0.1, "n": 5}}
    cross = judge_spreads(cross_simulator(_demo_pairs()), {"yade1": ens})
    assert cross.iloc[0]["spread_of"] == "yade"
    assert cross.iloc[0]["spread"] == "within"  # LIGGGHTS's -13.92 is 1.8 s.d. from -12.5
    assert cross.iloc[0]["sd_eliminated_contacts_percent"] == pytest.approx((-13.92 + 12.5) / 0.8)


def test_per_simulator_pairs_point_to_the_seeds():
    from comparison.report.parity import cross_simulator, parity_by_law

    ok = _demo_pairs().assign(creation="per-simulator")
    cell = parity_by_law(cross_simulator(ok), "out")["sjkr"]
    assert "a single pair cannot decide" in cell and "TOST over seeds" in cell
    assert "cohesion-study spread" not in cell


def test_the_page_does_not_call_an_undecided_pair_a_miss(campaign):
    out, _ = campaign
    html = report(out).read_text()
    assert "bulk parity (job by job)" in html
    assert "a single pair cannot decide" in html
    assert "pairs within every target;" not in html  # the old cell, read as a verdict
    assert "No pair has a measured spread" in html


def test_the_page_judges_a_pair_against_its_spread(campaign):
    """A spread.json of one LIGGGHTS job (the command's default place) turns that law's
    cell from "cannot decide" into a judgement against the ensemble."""
    out, _ = campaign
    from comparison.report.parity import cross_simulator

    pair = cross_simulator(ok_jobs(job_table(out, write=False)))
    pair = pair[pair["law"] == "sjkr"].iloc[0]
    lig = {"job_id": pair["job_id_liggghts"]}
    # spread.json's units: porosity as a fraction (the page's pairs are in percent)
    rec = {"job_id": lig["job_id"], "simulator": "liggghts", "law": "sjkr", "finished": 7,
           "metrics": {"max_punch_force": {"mean": pair["max_punch_force_yade"] + 5.0,
                                           "sd": 10.0, "n": 7},
                       "eliminated_contacts_percent": {
                           "mean": pair["eliminated_contacts_percent_yade"], "sd": 1.0,
                           "n": 7},
                       "porosity_final": {"mean": pair["porosity_final_yade"] / 100.0,
                                          "sd": 0.001, "n": 7}}}
    folder = out / "_spread" / lig["job_id"]
    folder.mkdir(parents=True)
    (folder / "spread.json").write_text(json.dumps(rec))
    try:
        html = report(out).read_text()
        assert "1 of 1 pairs within 3 s.d. of their spread" in html
        parity = pd.read_csv(out / "report" / "parity.csv")
        judged = parity[parity["spread"].notna()]
        assert list(judged["job_id_liggghts"]) == [lig["job_id"]]
        assert judged["spread"].item() == "within" and judged["spread_of"].item() == "liggghts"
        assert judged["sd_max_punch_force"].item() == pytest.approx(-0.5)
    finally:
        (folder / "spread.json").unlink()
        folder.rmdir()
        (out / "_spread").rmdir()


def test_a_moved_campaign_is_named_where_it_is_now() -> None:
    from pathlib import Path

    from comparison.report.gallery import relocated

    run = "cohesion-study run configs/figures.yaml --out /scratch/me/figures --jobs 2"
    assert relocated(run, Path("out/figures")) == (
        "cohesion-study run configs/figures.yaml --out out/figures --jobs 2", True)
    assert relocated(run, Path("/scratch/me/figures")) == (run, False)
    assert relocated("cohesion-study run s.yaml", Path("x")) == ("cohesion-study run s.yaml", False)
    here = f"cohesion-study run s.yaml --out {Path('out/x').resolve()}"  # the same directory
    assert relocated(here, Path("out/x")) == ("cohesion-study run s.yaml --out out/x", False)
