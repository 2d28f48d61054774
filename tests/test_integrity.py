"""Job directories are checked against their id and recorded hashes before they are trusted."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest
from conftest import DEMO, ROOT

from comparison import jobs as J
from comparison.config.study import load_study
from comparison.integrity import (
    TamperedJob,
    verify_inputs,
    verify_jobdir,
    verify_results,
    write_results,
)
from comparison.io import content_id

#: setup 17, MP, linear, LIGGGHTS, seed 1 of the demo (its id is in README.md's plan table)
SELECT = {"setup": [17], "law": ["linear"], "simulator": ["liggghts"], "seed": [1]}


def cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "comparison", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300, env=dict(os.environ))


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    out = tmp_path_factory.mktemp("pristine")
    sel = J.select(J.expand(load_study(DEMO)), **SELECT)
    ((_, jobdir, written),) = J.prepare(sel, out)
    assert written
    return sel, jobdir


@pytest.fixture
def jobdir(pristine, tmp_path):
    """A fresh copy of the prepared job, with a sealed fake results.json and timeseries."""
    _, src = pristine
    d = tmp_path / "out" / src.name
    shutil.copytree(src, d)
    (d / "timeseries.csv").write_text("time,punch_force\n0,0\n1,5\n")
    write_results(d, {"job_id": d.name, "status": "ok", "max_punch_force": 5.0})
    return d


def test_the_seal_does_not_change_the_job_id(pristine):
    sel, d = pristine
    setup = json.loads((d / "setup.json").read_text())
    assert d.name == sel[0].job_id == setup["job_id"] == content_id(setup["spec"])
    assert d.name == "a8c5986be4a0f668"  # the id README.md's plan example shows
    assert set(setup["integrity"]["files"]) == {"particles.txt", "matrix.stl",
                                                "lower_punch.stl", "upper_punch.stl"}


def test_an_untouched_directory_passes(jobdir):
    assert verify_jobdir(jobdir)["job_id"] == jobdir.name
    assert verify_results(jobdir)["max_punch_force"] == 5.0


def _edit_json(path, change):
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")


TAMPER = [
    ("spec", lambda d: _edit_json(d / "setup.json",
                                  lambda s: s["spec"].update(timestep=1e-6)), "spec hashes to"),
    ("job_id", lambda d: _edit_json(d / "setup.json",
                                    lambda s: s.update(job_id="0" * 16)), "the record says"),
    ("derived", lambda d: _edit_json(d / "setup.json",
                                     lambda s: s["derived"].update(n_particles=3)),
     "setup.json was edited"),
    ("hashes-removed", lambda d: _edit_json(d / "setup.json", lambda s: s.pop("integrity")),
     "no input hashes"),
    ("particles", lambda d: (d / "particles.txt").write_text(
        (d / "particles.txt").read_text().replace(" 0.00105 ", " 0.00106 ", 1)),
     "particles.txt"),
    ("stl", lambda d: (d / "matrix.stl").write_text(
        (d / "matrix.stl").read_text()[:-40]), "matrix.stl"),
    ("stl-missing", lambda d: (d / "upper_punch.stl").unlink(), "input file missing"),
    ("results", lambda d: _edit_json(d / "results.json",
                                     lambda r: r.update(max_punch_force=5.05)),
     "results.json was edited"),
    ("results-unsealed", lambda d: _edit_json(d / "results.json",
                                              lambda r: r.pop("record_sha256")),
     "no record digest"),
    ("results-garbage", lambda d: (d / "results.json").write_text("{not json"), "unreadable"),
    ("timeseries", lambda d: (d / "timeseries.csv").write_text("time,punch_force\n0,0\n1,6\n"),
     "timeseries.csv"),
]


@pytest.mark.parametrize(("what", "tamper", "words"), TAMPER, ids=[t[0] for t in TAMPER])
def test_tampering_is_detected(jobdir, what, tamper, words):
    tamper(jobdir)
    with pytest.raises(TamperedJob) as info:
        verify_jobdir(jobdir)
    assert words in info.value.render()
    assert info.value.fix


def test_a_directory_renamed_to_another_id_is_refused(jobdir):
    moved = jobdir.parent / ("f" * 16)
    jobdir.rename(moved)
    with pytest.raises(TamperedJob, match="the directory is ffffffffffffffff"):
        verify_inputs(moved)


@pytest.mark.parametrize("what", ["spec", "particles", "results"])
def test_run_prepare_and_reproduce_refuse_a_tampered_directory(jobdir, what):
    """Exit 2 with the file named, before any simulator starts and before anything is written."""
    dict((t[0], t[1]) for t in TAMPER)[what](jobdir)
    out = jobdir.parent
    study_args = [DEMO, "--out", out, *(x for k, v in SELECT.items() for x in (f"--{k}", v[0]))]
    before = sorted(p.name for p in out.iterdir())
    for args in (["run", *study_args, "--no-progress"], ["prepare", *study_args],
                 ["reproduce", jobdir], ["collect", out], ["report", out]):
        res = cli(*args)
        assert res.returncode == 2, (args, res.stdout, res.stderr)
        assert "Traceback" not in res.stderr
        assert res.stderr.startswith("cohesion-study: error: ") and str(jobdir) in res.stderr
    assert sorted(p.name for p in out.iterdir()) == before


def test_collect_accepts_an_untouched_campaign(jobdir):
    out = jobdir.parent
    res = cli("collect", out)
    assert res.returncode == 0, res.stderr
    assert (out / "results.csv").is_file()


def test_run_job_refuses_tampered_inputs(jobdir):
    dict((t[0], t[1]) for t in TAMPER)["stl"](jobdir)
    res = cli("run-job", jobdir)
    assert res.returncode == 2 and "matrix.stl" in res.stderr and "Traceback" not in res.stderr


def test_a_directory_prepared_before_the_hashes_existed_is_upgraded(pristine, tmp_path):
    sel, src = pristine
    d = tmp_path / src.name
    shutil.copytree(src, d)
    _edit_json(d / "setup.json", lambda s: s.pop("integrity"))
    ((_, _, written),) = J.prepare(sel, tmp_path)
    assert not written
    assert verify_inputs(d)["integrity"]["files"]["matrix.stl"]
    # ... but only when its files are what the spec renders to
    _edit_json(d / "setup.json", lambda s: s.pop("integrity"))
    (d / "particles.txt").write_text((d / "particles.txt").read_text() + "# edited\n")
    with pytest.raises(TamperedJob, match=r"particles\.txt"):
        list(J.prepare(sel, tmp_path))
