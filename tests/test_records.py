"""The resolved process in setup.json, its defaults on read, and the one failure record."""

from __future__ import annotations

import dataclasses
import json

from conftest import DEMO

from comparison import jobs as J
from comparison.config.sections import Process, spec_process
from comparison.config.study import load_study
from comparison.measure import results


def _job():
    return J.expand(load_study(DEMO))[0]


def test_setup_json_carries_every_process_key():
    process = J.resolved_setup(_job())["spec"]["process"]
    given = {"settling_time", "settling"} & set(process)
    assert len(given) == 1  # of the two settling protocols only the one given (old ids hold)
    # the diametral test (``strength``) is left out when absent, as a settling protocol is
    keys = {f.name for f in dataclasses.fields(Process)} - {"settling_time", "settling",
                                                             "strength"}
    assert "strength" not in process
    assert keys | given == set(process)


def test_spec_process_resolves_a_key_an_old_setup_lacks():
    spec = _job().spec
    old = {k: v for k, v in spec["process"].items()
           if k not in ("creation", "settle_simulator", "settling_cohesion")}
    resolved = spec_process({**spec, "process": old})
    assert resolved["creation"] == "per-simulator"
    assert resolved["settle_simulator"] == "liggghts"
    assert resolved["settling_cohesion"] is True
    assert set(resolved) == set(spec_process(spec)) and old.items() <= resolved.items()
    assert "creation" not in old  # the record read is left as it was


def test_failed_results_one_record(tmp_path):
    job = _job()
    d = tmp_path / job.job_id
    setup = json.loads(J.render_job(job)["setup.json"])
    res = results.failed_results(d, setup, "boom", info={"wall_time": float("inf"),
                                                          "mode": "full", "skip": [1]},
                                 log=d / "yade.log")
    assert set(results.RESULT_KEYS) <= set(res)
    assert (res["status"], res["failure_reason"], res["job_id"]) == ("failed", "boom", job.job_id)
    assert (res["simulator"], res["law"], res["friction_cap"]) == (
        job.simulator, job.law, job.friction_cap)
    assert res["wall_time"] is None and res["mode"] == "full" and "skip" not in res
    assert res["log"] == "yade.log" and res["stable"] is None
    unknown = results.failed_results(d, None, "crashed")
    assert (unknown["job_id"], unknown["simulator"], unknown["law"]) == (
        job.job_id, "unknown", "unknown")
    assert set(results.RESULT_KEYS) <= set(unknown)
