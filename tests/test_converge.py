"""``cohesion-study converge``: refined job dirs, the table, the verdicts, a real run."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest
from tiny import tiny_study

from comparison import jobs, targets
from comparison.cli import main as cli
from comparison.config.errors import InputError
from comparison.config.study import load_study
from comparison.diagnostics import converge as C

LIGGGHTS_ONLY = ("simulators: [yade, liggghts]", "simulators: [liggghts]")
SETUP_17 = "{id: 17, timestep: {MP: 2.0e-6}"


def tiny_job(root: Path, extra: list[tuple[str, str]] | None = None) -> tuple[jobs.Job, Path]:
    root.mkdir(parents=True, exist_ok=True)
    study = load_study(tiny_study(root, [LIGGGHTS_ONLY, *(extra or [])]))
    sel = jobs.select(jobs.expand(study), setup=[17], law=["linear"], seed=[1])
    job, d, _ = next(iter(jobs.prepare(sel, root / "jobs")))
    return job, d


def test_refined_job_is_the_job_a_study_with_that_timestep_defines(tmp_path):
    _, d = tiny_job(tmp_path / "a")
    setup = json.loads((d / "setup.json").read_text())
    fine_job, fine_dir = tiny_job(tmp_path / "b", [(SETUP_17, "{id: 17, timestep: {MP: 1.0e-6}")])
    refined = C.refined_setup(setup, 2)
    assert refined["job_id"] == fine_job.job_id != setup["job_id"]
    assert refined["spec"] == fine_job.spec
    expected = json.loads((fine_dir / "setup.json").read_text())
    assert refined["derived"] == expected["derived"]
    assert refined["converge"] == {"parent": setup["job_id"], "factor": 2}
    assert C.refined_setup(refined, 2)["converge"]["parent"] == setup["job_id"]
    level = C.prepare_level(d, tmp_path / "conv", 2)
    assert level.name == refined["job_id"]
    for name in ("particles.txt", "matrix.stl", "lower_punch.stl", "upper_punch.stl"):
        assert (level / name).read_bytes() == (d / name).read_bytes()
    mtime = (level / "setup.json").stat().st_mtime_ns
    assert C.prepare_level(d, tmp_path / "conv", 2) == level  # idempotent
    assert (level / "setup.json").stat().st_mtime_ns == mtime


def ok(**metrics: object) -> dict:
    return {"status": "ok", **metrics}


def verdicts(levels: list[dict]) -> dict[str, str]:
    return {r["metric"]: r["verdict"] for r in C.table(levels)}


def test_table_changes_and_verdicts():
    base = dict(eliminated_contacts_percent=2.0, porosity_initial=0.6, porosity_final=0.2,
                stable=True, instability_gap=None, peak_kinetic_energy=1e-4,
                peak_kinetic_energy_rotational=1e-5, wall_time=10.0)
    levels = [ok(max_punch_force=3000.0, **base),
              ok(max_punch_force=3050.0, **{**base, "wall_time": 20.0})]
    rows = {r["metric"]: r for r in C.table(levels)}
    assert rows["max_punch_force"]["changes"] == [pytest.approx(-50.0 / 3050.0)]
    assert rows["max_punch_force"]["verdict"] == "converged"  # 1.6 % < 3 %
    assert rows["wall_time"]["verdict"] == "not judged"
    assert rows["instability_gap"]["verdict"] == "converged"  # absent at both
    # a coarse level that loses force and turns unstable
    coarse = ok(max_punch_force=2000.0, **{**base, "stable": False, "instability_gap": 0.012,
                                           "peak_kinetic_energy": 0.05})
    v = verdicts([coarse, *levels])
    assert v["max_punch_force"] == v["stable"] == v["instability_gap"] == "not converged"
    assert v["peak_kinetic_energy"] == "not converged"
    assert v["porosity_final"] == "converged"
    # 3 levels: the finer pair must agree too
    drift = ok(max_punch_force=3200.0, **base)
    assert verdicts([levels[0], levels[1], drift])["max_punch_force"] == "not converged"
    # a failed level converges nothing
    failed = {"status": "failed", "failure_reason": "NaN"}
    assert set(verdicts([failed, levels[1]]).values()) == {"not converged", "not judged"}
    assert C.within("absolute", 0.005, 0.204, 0.2) and not C.within("absolute", 0.005, 0.21, 0.2)
    # the force tolerance sits above the measured stable scatter (1.9 %), below 4 % losses
    assert C.within("relative", targets.CONVERGE["max_punch_force"][1], 3884.0, 3961.0)
    assert not C.within("relative", targets.CONVERGE["max_punch_force"][1], 3708.0, 3862.0)


@pytest.mark.liggghts
def test_converge_command_on_a_tiny_job(tmp_path, capsys):
    _, d = tiny_job(tmp_path)
    camp = tmp_path / "camp"
    jobdir = camp / d.name
    shutil.copytree(d, jobdir)
    code = cli(["converge", str(jobdir), "--levels", "3"])
    printed = capsys.readouterr().out
    out = camp / "_converge" / d.name
    record = json.loads((out / "converge.json").read_text())
    assert code == (0 if record["converged"] else 1)
    assert [lv["factor"] for lv in record["levels"]] == [1, 2, 4]
    assert [lv["status"] for lv in record["levels"]] == ["ok"] * 3
    assert record["levels"][0]["job_id"] == d.name
    assert (jobdir / "results.json").exists()  # the original ran first
    for lv in record["levels"][1:]:
        res = json.loads((out / lv["job_id"] / "results.json").read_text())
        setup = json.loads((out / lv["job_id"] / "setup.json").read_text())
        assert setup["spec"]["timestep"] == pytest.approx(2e-6 / lv["factor"])
        assert res["n_steps"] == setup["derived"]["n_steps"]
    assert {r["metric"] for r in record["metrics"]} == set(C.METRICS)
    csv = pd.read_csv(out / "converge.csv")
    assert list(csv["metric"]) == list(C.METRICS)
    assert {"value dt", "value dt/2", "value dt/4", "change dt vs dt/2",
            "change dt/2 vs dt/4", "verdict"} <= set(csv.columns)
    porosity = next(r for r in record["metrics"] if r["metric"] == "porosity_final")
    assert porosity["verdict"] == "converged"  # measured: within 0.06 points
    assert "max_punch_force" in printed and d.name in printed
    # finished levels are not run again; a level dir is not a job to converge
    again = C.converge(jobdir, 3)
    assert [lv["job_id"] for lv in again["levels"]] == [lv["job_id"] for lv in record["levels"]]
    assert again["metrics"] == record["metrics"]
    # an original whose results.json predates the stability keys: evaluated, not None
    res = json.loads((jobdir / "results.json").read_text())
    (jobdir / "results.json").write_text(json.dumps(
        {k: v for k, v in res.items() if k not in ("stable", "peak_kinetic_energy")}))
    assert C.converge(jobdir, 3)["metrics"] == record["metrics"]
    with pytest.raises(InputError, match="already a convergence level"):
        C.converge(out / record["levels"][1]["job_id"])


@pytest.mark.yade
def test_converge_a_tiny_yade_job(tmp_path):
    root = tmp_path / "y"
    root.mkdir()
    study = load_study(tiny_study(root, [("simulators: [yade, liggghts]", "simulators: [yade]")]))
    sel = jobs.select(jobs.expand(study), setup=[17], law=["linear"], seed=[1])
    _, d, _ = next(iter(jobs.prepare(sel, root / "jobs")))
    record = C.converge(d, 2, tmp_path / "levels")
    assert [lv["status"] for lv in record["levels"]] == ["ok", "ok"]
    fine = json.loads((tmp_path / "levels" / record["levels"][1]["job_id"] / "results.json")
                      .read_text())
    assert fine["simulator"] == "yade" and fine["stable"] is True
    rows = {r["metric"]: r for r in record["metrics"]}
    assert rows["stable"]["values"] == [True, True] and rows["stable"]["verdict"] == "converged"
    # porosity of a tens-of-spheres bed moves by about half a point between dt and dt/2:
    # check that the verdict is the tolerance's, whichever it is
    kind, tol = targets.CONVERGE["porosity_final"]
    assert kind == "absolute"
    coarse, fine_value = rows["porosity_final"]["values"]
    within = abs(fine_value - coarse) <= tol
    assert rows["porosity_final"]["verdict"] == ("converged" if within else "not converged")
    assert rows["porosity_initial"]["verdict"] == "converged"  # the same poured bed
    assert (tmp_path / "levels" / "converge.csv").exists()
