"""The cost model: its arithmetic, calibration, the longest-first schedule, plan --cost, run order.

Nothing here runs a simulator: finished jobs are prepared with the project's own
writers (``prepare``, ``integrity.write_results``) and given made-up wall times,
so every expectation is computed by hand from them.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import DEMO, ROOT, STUDY, TEMPLATE
from test_cli import cli
from tiny import tiny_study

from comparison.campaigns import campaign, cost
from comparison.config.errors import InputError
from comparison.config.study import load_study
from comparison.integrity import TamperedJob, write_results
from comparison.jobs import expand, prepare, select

PARITY = ROOT / "configs" / "parity.yaml"


def _finish(jobdir: Path, simulator: str, law: str, wall_time: float, n_steps: int,
            status: str = "ok", threads: int = 1) -> None:
    """A results.json as a run leaves it (sealed), with made-up numbers."""
    write_results(jobdir, {"status": status, "job_id": jobdir.name, "simulator": simulator,
                           "law": law, "wall_time": wall_time, "n_steps": n_steps,
                           "threads": threads})


@pytest.fixture(scope="module")
def tiny_jobs(tmp_path_factory):
    study = load_study(tiny_study(tmp_path_factory.mktemp("study")))
    return select(expand(study), seed=[1])


# ---------------------------------------------------------------- arithmetic


def test_a_job_costs_steps_times_particles_times_its_rate():
    jobs = select(expand(load_study(TEMPLATE)), setup=[17], seed=[1])  # per-simulator
    table = cost.rate_table(defaults={("yade", None): 1e-6, ("liggghts", None): 1e-7,
                                      ("yade", "sjkr"): 3e-6})
    items = {(it.law, it.simulator): it for it in cost.work_items(jobs, table)}
    assert len(items) == 6 and {it.kind for it in items.values()} == {"job"}
    # setup 17: at most 0.2 s settling + 17 mm / 0.5 m/s + 8 mm / 0.5 m/s + 0.05 s = 0.3 s
    # at 2e-6 s
    assert {it.n_steps for it in items.values()} == {150_000}
    assert {it.n_particles for it in items.values()} == {556}
    assert items["linear", "yade"].seconds == pytest.approx(150_000 * 556 * 1e-6)  # 83.4 s
    assert items["sjkr", "yade"].seconds == pytest.approx(150_000 * 556 * 3e-6)  # per law
    assert items["sjkr", "liggghts"].seconds == pytest.approx(8.34)


def test_shared_creation_prices_compaction_and_one_settling_run_per_bed():
    jobs = select(expand(load_study(PARITY)), psd=["MP"], seed=[1])  # setups 16, 17
    table = cost.rate_table(defaults={("yade", None): 1e-6, ("liggghts", None): 1e-7})
    items = cost.work_items(jobs, table)
    settles = [it for it in items if it.kind == "settle"]
    compaction = [it for it in items if it.kind == "job"]
    # the bed depends on PSD, seed, law, timestep, tolerance — not on the punch speed:
    # setups 16 and 17 share it, so one settling run per law
    assert len(compaction) == 12 and len(settles) == 3
    assert {it.simulator for it in settles} == {"liggghts"}
    # at most 0.2 s at 2e-6 s (settling until rest: max_time)
    assert {it.n_steps for it in settles} == {100_000}
    setup17 = [it for it in compaction if it.setup == 17]
    assert {it.n_steps for it in setup17} == {50_000}  # 150 000 minus the settling
    assert {it.settle_key for it in compaction} == {it.job_id.removeprefix("_settled/")
                                                    for it in settles}
    assert settles[0].seconds == pytest.approx(100_000 * 556 * 1e-7)


def test_rate_lookup_order():
    cal = {("yade", "linear"): cost.Rate("yade", "linear", 1.0, 3, "A"),
           ("yade", None): cost.Rate("yade", None, 2.0, 5, "A")}
    table = cost.rate_table(cal, defaults={("yade", "sjkr"): 3.0, ("yade", None): 4.0,
                                           ("liggghts", "sjkr"): 5.0, ("liggghts", None): 6.0})
    assert table.rate("yade", "linear").seconds == 1.0  # calibrated (simulator, law)
    assert table.rate("yade", "sjkr").seconds == 2.0  # calibrated simulator beats a default
    assert table.rate("liggghts", "sjkr").seconds == 5.0  # default (simulator, law)
    assert table.rate("liggghts", "linear").seconds == 6.0  # default simulator
    assert table.rate("liggghts", "linear").n_jobs == 0
    with pytest.raises(ValueError, match="no rate for simulator 'chrono'"):
        table.rate("chrono", "linear")


def test_default_table_covers_every_simulator():
    for sim in ("yade", "liggghts"):
        assert cost.DEFAULT_RATES[sim, None] > 0


# ---------------------------------------------------------------- calibration


def test_calibration_is_the_median_per_simulator_and_law(tiny_jobs, tmp_path):
    out = tmp_path / "campaign"
    dirs = {(j.setup.id, j.law, j.simulator): d for j, d, _ in prepare(tiny_jobs, out)}
    n = 24 * 1000  # tiny: 24 particles; 1000 steps each
    _finish(dirs[16, "linear", "yade"], "yade", "linear", 1e-3 * n, 1000)
    _finish(dirs[17, "linear", "yade"], "yade", "linear", 2e-3 * n, 1000)
    _finish(dirs[16, "sjkr", "yade"], "yade", "sjkr", 1e-2 * n, 1000)  # an outlier
    _finish(dirs[16, "linear", "liggghts"], "liggghts", "linear", 4e-6 * 2 * n, 2000)
    _finish(dirs[17, "linear", "liggghts"], "liggghts", "linear", 1.0, 1000, "failed")
    (out / "_settled" / "abc").mkdir(parents=True)  # shared settling runs are no job
    rates = cost.calibrate([out])
    assert rates["yade", "linear"].seconds == pytest.approx(1.5e-3)  # median of 1e-3, 2e-3
    assert rates["yade", "linear"].n_jobs == 2
    assert rates["yade", "sjkr"].seconds == pytest.approx(1e-2)
    assert rates["yade", None].seconds == pytest.approx(2e-3)  # median of the three
    assert rates["yade", None].n_jobs == 3
    assert rates["liggghts", "linear"].seconds == pytest.approx(4e-6)  # the failed job is out
    assert rates["liggghts", None].n_jobs == 1
    assert rates["yade", None].source == str(out)


def test_a_job_on_more_threads_counts_its_core_seconds(tiny_jobs, tmp_path):
    out = tmp_path / "campaign"
    (d,) = [d for _, d, _ in prepare(tiny_jobs[:1], out)]
    _finish(d, "yade", "sjkr", 24 * 1000 * 1e-3, 1000, threads=2)
    assert cost.calibrate([out])["yade", "sjkr"].seconds == pytest.approx(2e-3)


def test_calibration_refuses_a_directory_without_finished_jobs(tiny_jobs, tmp_path):
    out = tmp_path / "campaign"
    dirs = [d for _, d, _ in prepare(tiny_jobs[:2], out)]
    _finish(dirs[0], "yade", "linear", 1.0, 1000, "failed")
    with pytest.raises(InputError, match="no finished job to calibrate from") as err:
        cost.calibrate([out])
    assert err.value.file == str(out)
    with pytest.raises(InputError, match="not a directory"):
        cost.calibrate([tmp_path / "none"])


def test_calibration_reads_results_through_the_integrity_check(tiny_jobs, tmp_path):
    out = tmp_path / "campaign"
    (d,) = [d for _, d, _ in prepare(tiny_jobs[:1], out)]
    _finish(d, "yade", "linear", 10.0, 1000)
    res = json.loads((d / "results.json").read_text())
    res["wall_time"] = 1.0  # edited after the run: the digest no longer matches
    (d / "results.json").write_text(json.dumps(res))
    with pytest.raises(TamperedJob, match="edited after the run"):
        cost.calibrate([out])


# ---------------------------------------------------------------- schedule and totals


def test_lpt_makespan_on_a_constructed_case():
    # longest first on 2 workers: 3 | 3, then 2 -> 5 | 5, then 2 -> 7 (optimum 6: 3+3 | 2+2+2)
    assert cost.lpt_makespan([2, 3, 2, 3, 2], 2) == 7
    assert cost.lpt_makespan([2, 3, 2, 3, 2], 1) == 12
    assert cost.lpt_makespan([2, 3, 2, 3, 2], 3) == 5  # 3 | 3 | 2, 2 -> 4, 2 -> 5
    assert cost.lpt_makespan([2, 3, 2, 3, 2], 9) == 3
    with pytest.raises(ValueError):
        cost.lpt_makespan([1], 0)


def test_cores_for_a_deadline():
    # 12 units in 6: the bound says 2 workers, longest first needs 3 (makespan 7, then 5)
    assert cost.cores_for([2, 3, 2, 3, 2], deadline=6) == 3
    assert cost.cores_for([10] * 5, deadline=20) == 3  # 20 | 20 | 10
    assert cost.cores_for([10] * 5, deadline=50) == 1
    assert cost.cores_for([30, 1], deadline=20) is None  # the longest alone is too long


def _item(job_id: str, setup: int, simulator: str, steps: int) -> cost.Item:
    return cost.Item(job_id, "job", setup, "MP", "linear", simulator, 1, steps, 10,
                     cost.Rate(simulator, None, 0.5))


def test_totals_per_group():
    items = [_item("a", 1, "yade", 4), _item("b", 2, "yade", 2), _item("c", 1, "liggghts", 6)]
    assert [it.seconds for it in items] == [20, 10, 30]
    assert cost.totals(items, "simulator") == [cost.Total("liggghts", 1, 30, 30),
                                               cost.Total("yade", 2, 30, 20)]
    assert cost.totals(items, "setup") == [cost.Total("1", 2, 50, 30),
                                           cost.Total("2", 1, 10, 10)]


def test_longest_first_breaks_ties_by_name():
    assert cost.longest_first({"b": 1.0, "c": 5.0, "a": 1.0, "d": 5.0}) == ["c", "d", "a", "b"]


# ---------------------------------------------------------------- the command line


def test_plan_cost_of_the_full_study():
    res = cli("plan", STUDY, "--cost", "--json", "--jobs", 4)
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    assert len(data["jobs"]) == 918
    for row in data["jobs"]:
        key = (row["simulator"], row["law"])
        rate = cost.DEFAULT_RATES.get(key, cost.DEFAULT_RATES[row["simulator"], None])
        assert row["expected_cpu_s"] == pytest.approx(row["n_steps"] * row["n_particles"]
                                                      * rate)
    total = sum(r["expected_cpu_s"] for r in data["jobs"])
    assert data["totals"]["all"]["cpu_s"] == pytest.approx(total)
    assert sum(t["cpu_s"] for t in data["totals"]["simulator"]) == pytest.approx(total)
    assert sum(t["n_items"] for t in data["totals"]["setup"]) == 918
    assert data["wall_clock_s"] == pytest.approx(cost.lpt_makespan(
        [r["expected_cpu_s"] for r in data["jobs"]], 4))
    # setup 10 (250 s at 1e-6 s on UD) in YADE alone takes longer than a day
    assert data["cores_for_one_day"] is None
    assert data["longest"]["setup"] == 10 and data["longest"]["simulator"] == "yade"
    fit = [r["expected_cpu_s"] for r in data["jobs"] if r["expected_cpu_s"] <= cost.DAY]
    assert data["within_one_day"] == {"n_runs": len(fit), "cpu_s": pytest.approx(sum(fit)),
                                      "cores": cost.cores_for(fit)}
    text = cli("plan", STUDY, "--cost")
    assert text.returncode == 0, text.stderr
    assert "# 918 jobs" in text.stdout
    assert f"total: {total / 3600:,.0f} CPU h" in text.stdout
    assert "one day: no number of cores" in text.stdout
    assert "longer than run's default --timeout" in text.stderr


def test_plan_cost_calibrated(tiny_jobs, tmp_path):
    out = tmp_path / "campaign"
    (d,) = [d for j, d, _ in prepare(tiny_jobs, out) if (j.setup.id, j.law, j.simulator)
            == (17, "linear", "liggghts")]
    _finish(d, "liggghts", "linear", 24 * 1000 * 1e-5, 1000)  # 1e-5 s per particle-step
    res = cli("plan", DEMO, "--cost", "--json", "--setup", 17, "--seed", 1,
              "--calibrate", out)
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    rows = {(r["law"], r["simulator"]): r for r in data["jobs"]}
    # every LIGGGHTS law falls back to the calibrated per-simulator rate; YADE keeps the defaults
    assert rows["sjkr", "liggghts"]["expected_cpu_s"] == pytest.approx(100_000 * 556 * 1e-5)
    assert rows["sjkr", "yade"]["rate"] == cost.DEFAULT_RATES["yade", "sjkr"]
    used = {(r["simulator"], r["law"]): r for r in data["rates"]}
    assert used["liggghts", None]["n_jobs"] == 1 and used["liggghts", None]["source"] == str(out)
    res = cli("plan", DEMO, "--cost", "--setup", 17, "--calibrate", out, "--jobs", 2)
    assert res.returncode == 0, res.stderr
    assert "one day: 1 core (longest first)" in res.stdout


def test_plan_cost_refuses_a_calibration_directory_without_finished_jobs(tmp_path):
    (tmp_path / "empty").mkdir()
    res = cli("plan", DEMO, "--cost", "--calibrate", tmp_path / "empty")
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert f"{tmp_path / 'empty'}: no finished job to calibrate from" in res.stderr
    res = cli("plan", DEMO, "--calibrate", tmp_path / "empty")
    assert res.returncode == 2 and "only used with --cost" in res.stderr
    res = cli("plan", DEMO, "--cost", "--jobs", 0)
    assert res.returncode == 2 and "--jobs must be >= 1" in res.stderr


# ---------------------------------------------------------------- run: order and ETA


class _Bar:
    def __init__(self, total: float, n_jobs: int, enabled: bool) -> None:
        self.total, self.updates = total, []

    def update(self, n: float) -> None:
        self.updates.append(n)

    def set_postfix_str(self, *args, **kwargs) -> None:
        pass

    def close(self) -> None:
        pass


def test_run_starts_longest_first_and_counts_modelled_cost(tiny_jobs, tmp_path, monkeypatch):
    out = tmp_path / "campaign"
    started: list[str] = []
    bars: list[_Bar] = []

    def fake_run(todo, workers, task, done, again, stop):
        for d in todo:
            started.append(d.name)
            done(campaign.Outcome(str(d), "ok"))

    def fake_progress(total, n_jobs, enabled):
        bars.append(_Bar(total, n_jobs, enabled))
        return bars[-1]

    monkeypatch.setattr(campaign, "_run_local", fake_run)
    monkeypatch.setattr(campaign, "_progress", fake_progress)
    campaign.run_campaign(tiny_jobs, out, workers=2, progress=False)
    table = cost.rate_table()
    expected = {it.job_id: it.seconds for it in cost.work_items(tiny_jobs, table)}
    assert started == sorted(expected, key=lambda j: (-expected[j], j))
    assert len(started) == 12
    by_id = {j.job_id: j for j in tiny_jobs}
    first, last = by_id[started[0]], by_id[started[-1]]
    # YADE at the lower punch speed (more steps) first, LIGGGHTS at the higher one last
    assert (first.simulator, first.setup.id) == ("yade", 16)
    assert (last.simulator, last.setup.id) == ("liggghts", 17)
    assert expected[started[0]] > expected[started[-1]]
    # the bar counts modelled milliseconds: ETA = remaining modelled cost / observed rate
    assert abs(bars[0].total - 1000 * sum(expected.values())) <= len(expected)  # rounding
    assert bars[0].updates == [campaign.progress_units(expected[j]) for j in started]
    # whole units: the bar ends at exactly its total (float seconds overshot it by rounding,
    # and tqdm warned "clamping frac to range [0, 1]" with an ETA of -00:00)
    assert sum(bars[0].updates) == bars[0].total


def test_run_rates_its_jobs_on_the_campaigns_finished_ones(tiny_jobs, tmp_path, monkeypatch):
    out = tmp_path / "campaign"
    dirs = {(j.setup.id, j.law, j.simulator): d for j, d, _ in prepare(tiny_jobs, out)}
    # a LIGGGHTS job finished at 1e-3 s per particle-step, 40× the YADE defaults
    _finish(dirs[17, "linear", "liggghts"], "liggghts", "linear", 24 * 1000 * 1e-3, 1000)
    started: list[str] = []
    monkeypatch.setattr(campaign, "_run_local",
                        lambda todo, workers, *rest: started.extend(d.name for d in todo))
    summary = campaign.run_campaign(tiny_jobs, out, progress=False)
    assert summary.skipped == 1 and len(started) == 11
    sims = [{j.job_id: j for j in tiny_jobs}[name].simulator for name in started]
    assert sims == ["liggghts"] * 5 + ["yade"] * 6


def test_remaining_cost_counts_each_settling_run_still_due_once():
    model = campaign.ModelledCosts({"a": 1.0, "b": 2.0, "c": 4.0}, {"k": 5.0},
                                   {"a": "k", "b": "k", "c": "done"})
    assert model.remaining(["a", "b"]) == 8.0  # 1 + 2 + the bed they share, once
    assert model.remaining(["c"]) == 4.0  # its bed is settled already
    assert model.remaining([]) == 0.0
    assert model.remaining_units(["a", "b"]) == 8000 and model.remaining_units([]) == 0


def test_disk_space_a_job_needs_is_steps_times_particles_times_its_rate(tiny_jobs, tmp_path):
    """The figure the disk-full message gives: defaults, or the campaign's finished jobs."""
    job = tiny_jobs[0]
    need = cost.disk_bytes([job])[job.job_id]
    assert need == pytest.approx(job.n_steps * job.setup_particles
                                 * cost.DEFAULT_DISK_RATES[job.simulator])
    out = tmp_path / "campaign"
    dirs = {j.job_id: d for j, d, _ in prepare(tiny_jobs, out)}
    done = next(j for j in tiny_jobs if j.simulator == "liggghts")
    _finish(dirs[done.job_id], "liggghts", done.law, 1.0, 1000)
    rates = cost.disk_rates_from(dirs.values())
    size = cost.directory_bytes(dirs[done.job_id])
    assert size > 0
    assert rates["liggghts"] == pytest.approx(size / (1000 * done.setup_particles))
    assert rates["yade"] == cost.DEFAULT_DISK_RATES["yade"]  # no finished YADE job
