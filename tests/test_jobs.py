"""Job expansion, content-hashed ids, plan rows and prepared job directories."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import DEMO, ROOT, STUDY, TEMPLATE

from comparison import jobs as J
from comparison.config.study import load_study
from comparison.inputs.packing import min_gap

PLAN_KEYS = {"job_id", "setup", "psd", "law", "simulator", "seed", "timestep", "rayleigh_time",
             "rayleigh_percent", "tolerance", "n_facets", "punch_speed", "n_particles",
             "simulated_time", "n_steps"}


@pytest.fixture(scope="module")
def all_jobs(study):
    return J.expand(study)


def test_matrix_size(all_jobs):
    assert len(all_jobs) == 17 * 3 * 3 * 2 * 3
    assert len({j.job_id for j in all_jobs}) == len(all_jobs)


def test_plan_rows(all_jobs):
    rows = [J.plan_row(j) for j in J.select(all_jobs, seed=[1], simulator=["yade"])]
    assert all(PLAN_KEYS <= set(r) for r in rows)
    by = {(r["setup"], r["psd"], r["law"]): r for r in rows}
    r = by[(2, "MP", "sjkr2")]
    assert r["rayleigh_time"] == pytest.approx(2.13e-5, rel=2e-3)
    assert r["rayleigh_percent"] == pytest.approx(10, abs=1.0)
    assert {by[(2, p, "sjkr")]["n_particles"] for p in ("MP", "UD", "ND")} == {556, 922, 698}
    facets = [by[(s, "MP", "sjkr")]["n_facets"] for s in (7, 2, 8, 9)]  # 0.001 … 1 mm
    assert facets == sorted(facets, reverse=True) and len(set(facets)) == 4
    assert facets == [932, 296, 96, 32]
    # settling until rest for at most settling.max_time = 0.2 s: upper bounds
    assert by[(2, "MP", "sjkr")]["n_steps"] == round(0.375 / 2e-6)
    assert by[(10, "UD", "sjkr")]["simulated_time"] == pytest.approx(250.25)
    assert by[(17, "MP", "linear")]["process_time"] == pytest.approx(0.1)


def test_friction_caps_follow_the_study(all_jobs):
    caps = {j.law: j.friction_cap for j in all_jobs}
    assert caps == {"sjkr": "hertz_minus_cohesion", "sjkr2": "hertz_minus_cohesion",
                    "linear": "hertz"}


def test_job_id_is_a_content_hash(broken):
    base = J.expand(load_study(STUDY))[0]
    # labels that define nothing physical do not change ids
    renamed = J.expand(load_study(broken("name: ramirez-aragon-2018", "name: other")))[0]
    assert renamed.job_id == base.job_id
    # every defining value does
    for old, new in [("friction: 0.5", "friction: 0.45"),
                     ("clearance: 2.0e-5", "clearance: 3.0e-5"),
                     ("cohesion_energy_density: 3.0e6", "cohesion_energy_density: 2.0e6"),
                     ("die_height: 0.030", "die_height: 0.031")]:
        changed = J.expand(load_study(broken(old, new)))[0]
        assert changed.job_id != base.job_id, old


def test_job_id_is_stable():
    """Pinned: a change here means every existing job directory is invalidated."""
    job = J.select(J.expand(load_study(TEMPLATE)), setup=[16], law=["sjkr2"],
                   simulator=["liggghts"], seed=[1])[0]
    # d544...: since the demo settles until rest (process.settling); with the fixed
    # settling_time it was 7c8d50a6bbc7d3e9, which that protocol keeps (test_settling.py)
    assert job.job_id == hashlib_id(job.spec) == "d54445000952132d"


def hashlib_id(spec):
    import hashlib

    return hashlib.sha256(json.dumps(spec, sort_keys=True, separators=(",", ":"))
                          .encode()).hexdigest()[:16]


def test_shared_jobs_between_studies():
    """Jobs with the same content have the same id whatever study lists them: the test
    template's (per-simulator) are the study's, the demo's (shared beds) bulk parity's."""
    template_ids = {j.job_id for j in J.expand(load_study(TEMPLATE))}
    study_ids = {j.job_id for j in J.expand(load_study(STUDY))}
    assert template_ids <= study_ids
    demo_ids = {j.job_id for j in J.expand(load_study(DEMO))}
    parity_ids = {j.job_id for j in J.expand(load_study(ROOT / "configs" / "parity.yaml"))}
    assert len(demo_ids) == 12 and demo_ids <= parity_ids


@pytest.fixture(scope="module")
def prepared(tmp_path_factory, study):
    out = tmp_path_factory.mktemp("prep")
    sel = J.select(J.expand(study), setup=[2], psd=["UD"], law=["sjkr"], seed=[1, 2])
    done = list(J.prepare(sel, out))
    return sel, out, done


def test_prepare_writes_every_input(prepared):
    sel, out, done = prepared
    assert all(written for _, _, written in done)
    for job in sel:
        d = out / job.job_id
        assert sorted(p.name for p in d.iterdir()) == sorted(
            ["particles.txt", "matrix.stl", "lower_punch.stl", "upper_punch.stl", "setup.json"])
        setup = json.loads((d / "setup.json").read_text())
        assert setup["job_id"] == job.job_id and setup["spec"] == job.spec
        assert setup["derived"]["facets"] == {"matrix": 148, "lower_punch": 74,
                                              "upper_punch": 74}
        assert [s["name"] for s in setup["derived"]["schedule"]] == [
            "settling", "compaction", "retraction", "rest"]


def test_particle_file(prepared, study):
    sel, out, _ = prepared
    rows = (out / sel[0].job_id / "particles.txt").read_text().splitlines()
    assert rows[0].startswith("#")
    data = [r.split() for r in rows[1:]]
    assert len(data) == 922
    r = np.array([float(d[1]) for d in data])
    pos = np.array([[float(v) for v in d[4:7]] for d in data])
    assert min_gap(pos, r) > 0
    assert {d[3] for d in data} == {"material1", "material2"}
    assert [int(d[0]) for d in data] == list(range(1, 923))


def test_same_seed_gives_byte_identical_files(prepared, tmp_path):
    sel, out, _ = prepared
    again = list(J.prepare(sel[:1], tmp_path))
    a, b = out / sel[0].job_id, tmp_path / sel[0].job_id
    assert again[0][2]
    for name in ("particles.txt", "matrix.stl", "setup.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes()
    # another seed moves the particles but not the geometry
    c = out / sel[1].job_id
    assert (a / "particles.txt").read_bytes() != (c / "particles.txt").read_bytes()
    assert (a / "matrix.stl").read_bytes() == (c / "matrix.stl").read_bytes()


def test_prepare_is_idempotent(prepared):
    sel, out, _ = prepared
    from comparison.integrity import write_results

    marker = out / sel[0].job_id / "results.json"
    write_results(marker.parent, {"job_id": sel[0].job_id, "status": "ok"})
    before = marker.read_text()
    again = list(J.prepare(sel, out))
    assert not any(written for _, _, written in again)
    assert marker.read_text() == before


def test_render_is_in_memory(study):
    job = J.select(J.expand(study), setup=[9], psd=["MP"])[0]
    files = J.render_job(job)
    assert list(files)[-1] == "setup.json"
    assert files["matrix.stl"].count("facet normal") == 16
