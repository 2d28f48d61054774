"""The figures mark jobs flagged unstable (hollow markers) and jobs beyond their timestep
limit (×), with a legend entry for each; the gallery's README names the code's commit.

The factor and model figures are drawn from a synthetic job table, the time-series
figures from prepared jobs with a hand-written timeseries.csv; each check finds the
marker collections at the jobs' own coordinates.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from conftest import STUDY

from comparison import jobs as J
from comparison.config.study import load_study
from comparison.report import figures as F

#: % Rayleigh, tolerance (mm) and punch speed (m/s) of the table's setups: the timestep
#: factor's 1-4, the tolerance's 7, 2, 8 and the punch speed's 16, 17, 2.
LEVELS = {1: (5.0, 0.01, 0.2), 2: (10.0, 0.01, 0.2), 3: (15.0, 0.01, 0.2),
          4: (20.0, 0.01, 0.2), 7: (10.0, 0.001, 0.2), 8: (10.0, 0.1, 0.2),
          16: (10.0, 0.01, 0.1), 17: (10.0, 0.01, 0.05)}
#: (setup, law, simulator) -> (stable, dt / limit): one job unstable only, one beyond its
#: limit only, one both; every other job stable at dt / limit 0.5 (setup 7: not measured).
SPECIAL = {(4, "linear", "liggghts"): (False, 0.9), (3, "sjkr", "yade"): (True, 1.2),
           (4, "sjkr", "yade"): (False, 1.6)}


def campaign_table() -> pd.DataFrame:
    """Finished jobs as :func:`comparison.report.data.ok_jobs` gives them: MP, sjkr and
    linear in both codes, seed 1 (setup 2 also seed 2), every force distinct."""
    rows = []
    for setup, (rayleigh, tol, speed) in LEVELS.items():
        for law in ("sjkr", "linear"):
            for sim in ("liggghts", "yade"):
                for seed in (1, 2) if setup == 2 else (1,):
                    stable, ratio = SPECIAL.get((setup, law, sim), (True, 0.5))
                    rows.append({
                        "job_id": f"s{setup}-{law}-{sim}-{seed}", "status": "ok",
                        "setup": setup, "psd": "MP", "law": law, "simulator": sim,
                        "seed": seed, "model": f"{law}/{sim}", "rayleigh_percent": rayleigh,
                        "tolerance_mm": tol, "punch_speed": speed,
                        "max_punch_force": 3000.0 + 7.0 * len(rows),
                        "eliminated_contacts_percent": 1.0 + 0.01 * len(rows),
                        "wall_time": 10.0 + len(rows), "stable": stable,
                        "instability_gap": None if stable else 0.012,
                        "timestep_limit_ratio": None if setup == 7 else ratio})
    return pd.DataFrame(rows)


def collections(fig: Any, gid: str, ax: Any | None = None) -> list[Any]:
    """The scatter collections of ``fig`` (or of one axes) with a gid."""
    axes = [ax] if ax is not None else fig.axes
    return [c for a in axes for c in a.collections if c.get_gid() == gid]


def offsets(colls: list[Any]) -> set[tuple[float, float]]:
    return {(round(float(x), 6), round(float(y), 6)) for c in colls for x, y in c.get_offsets()}


def hollow(coll: Any) -> bool:
    """No face drawn: an empty face array ('none') or every face fully transparent."""
    faces = np.asarray(coll.get_facecolor())
    return len(faces) == 0 or bool(np.all(faces[:, 3] == 0.0))


def legend_entries(fig: Any) -> dict[str, Any]:
    """Every figure legend's label -> its handle."""
    return {t.get_text(): h for leg in fig.legends
            for t, h in zip(leg.get_texts(), leg.legend_handles, strict=True)}


def points(jobs: pd.DataFrame, x: str, y: str) -> set[tuple[float, float]]:
    return {(round(float(a), 6), round(float(b), 6)) for a, b in zip(jobs[x], jobs[y],
                                                                     strict=True)}


@pytest.fixture
def table() -> pd.DataFrame:
    return campaign_table()


def _special(table: pd.DataFrame, *keys: tuple[int, str, str]) -> pd.DataFrame:
    mask = [(s, law, sim) in keys for s, law, sim in
            zip(table["setup"], table["law"], table["simulator"], strict=True)]
    return table[mask]


def test_the_timestep_figure_draws_unstable_jobs_hollow_and_crosses_those_beyond(table):
    fig = F.draw_factor(table, "timestep")
    try:
        ax = fig.axes[0]  # max punch force, MP
        drawn = table[table["setup"].isin([1, 2, 3, 4])]
        unstable = _special(table, (4, "linear", "liggghts"), (4, "sjkr", "yade"))
        beyond = _special(table, (3, "sjkr", "yade"), (4, "sjkr", "yade"))
        xy = ("rayleigh_percent", "max_punch_force")
        hollows = collections(fig, F.GID_UNSTABLE, ax)
        filled = collections(fig, F.GID_JOBS, ax)
        assert hollows and all(hollow(c) for c in hollows)
        assert all(len(c.get_edgecolor()) and np.all(np.asarray(c.get_edgecolor())[:, 3] > 0)
                   for c in hollows), "a hollow marker keeps its edge"
        assert offsets(hollows) == points(unstable, *xy)
        assert filled and not any(hollow(c) for c in filled)
        assert offsets(filled) == points(drawn.drop(unstable.index), *xy)
        assert offsets(collections(fig, F.GID_BEYOND, ax)) == points(beyond, *xy)
        # every row of the figure marks the same jobs
        for row in fig.axes[:len(F.FACTOR_METRICS)]:
            assert len(offsets(collections(fig, F.GID_UNSTABLE, row))) == 2
            assert len(offsets(collections(fig, F.GID_BEYOND, row))) == 2
        entries = legend_entries(fig)
        n = len(drawn)
        assert f"hollow: flagged unstable (2 of {n} jobs)" in entries
        assert f"×: dt over the timestep limit (2 of {n} jobs)" in entries
        handle = entries[f"hollow: flagged unstable (2 of {n} jobs)"]
        assert handle.get_markerfacecolor() == "none"
        assert handle.get_marker() == "o"
        assert entries[f"×: dt over the timestep limit (2 of {n} jobs)"].get_marker() == "x"
    finally:
        F._plt().close(fig)


def test_a_figure_without_unstable_jobs_says_so_and_draws_none_hollow(table):
    fig = F.draw_factor(table, "tolerance")  # setups 7, 2, 8: all stable, 7 not measured
    try:
        assert collections(fig, F.GID_UNSTABLE) == [] and collections(fig, F.GID_BEYOND) == []
        assert not any(hollow(c) for c in collections(fig, F.GID_JOBS))
        n = int(table["setup"].isin([7, 2, 8]).sum())
        measured = int(table["setup"].isin([2, 8]).sum())
        entries = legend_entries(fig)
        assert f"hollow: flagged unstable (none of {n} jobs)" in entries
        assert f"×: dt over the timestep limit (0 of {measured} jobs)" in entries
    finally:
        F._plt().close(fig)
    legacy = table.drop(columns=["stable", "timestep_limit_ratio"])  # records before the keys
    fig = F.draw_factor(legacy, "timestep")
    try:
        assert collections(fig, F.GID_UNSTABLE) == []
        assert "×: dt over the timestep limit (limit not measured)" in legend_entries(fig)
    finally:
        F._plt().close(fig)


def test_the_models_figure_marks_the_jobs_behind_its_bars(table):
    fig = F.draw_models(table)
    try:
        for ax, metric in zip(fig.axes, F.FACTOR_METRICS, strict=True):
            unstable = _special(table, (4, "linear", "liggghts"), (4, "sjkr", "yade"))
            beyond = _special(table, (3, "sjkr", "yade"), (4, "sjkr", "yade"))
            hollows = collections(fig, F.GID_UNSTABLE, ax)
            assert hollows and all(hollow(c) for c in hollows)
            assert {y for _, y in offsets(hollows)} == {round(v, 6) for v in unstable[metric]}
            filled = collections(fig, F.GID_JOBS, ax)
            assert not any(hollow(c) for c in filled)
            assert len(offsets(filled)) == len(table) - len(unstable)
            assert {y for _, y in offsets(collections(fig, F.GID_BEYOND, ax))} == {
                round(v, 6) for v in beyond[metric]}
        entries = legend_entries(fig)
        assert f"hollow: flagged unstable (2 of {len(table)} jobs)" in entries
        measured = len(table) - int((table["setup"] == 7).sum())
        assert f"×: dt over the timestep limit (2 of {measured} jobs)" in entries
    finally:
        F._plt().close(fig)


@pytest.fixture
def series_jobs(tmp_path: Path) -> tuple[Path, pd.DataFrame]:
    """Setup 17, MP, linear, seed 1 in both codes with a compaction and an after-removal
    series: LIGGGHTS flagged unstable below 12 mm, YADE beyond its timestep limit."""
    study = load_study(STUDY)
    sel = J.select(J.expand(study), setup=[17], psd=["MP"], seed=[1], law=["linear"])
    rows = []
    for job, d, _ in J.prepare(sel, tmp_path):
        setup = json.loads((d / "setup.json").read_text())
        removal = setup["derived"]["matrix_removal_time"]
        t = np.union1d(np.round(np.arange(0.0, removal + 0.0505, 0.001), 9), [removal])
        compaction = t <= 0.1 + 1e-12
        gap = np.where(compaction, 0.02 - 0.12 * t, 0.008)
        pd.DataFrame({"time": t, "stage": np.where(compaction, "compaction", "removal"),
                      "punch_gap": gap, "punch_force": 1000.0 * (0.02 - gap) / 0.012,
                      "n_contacts": 1000 + (t > removal), "bed_top": 0.014,
                      "kinetic_energy": 1e-6 + t}).to_csv(d / "timeseries.csv", index=False)
        lig = job.simulator == "liggghts"
        rows.append({"job_id": job.job_id, "setup": 17, "psd": "MP", "seed": 1, "law": "linear",
                     "simulator": job.simulator, "creation": None,
                     "model": f"linear/{job.simulator}", "stable": not lig,
                     "instability_gap": 0.012 if lig else None,
                     "timestep_limit_ratio": 0.7 if lig else 1.4})
    return tmp_path, pd.DataFrame(rows)


def test_the_force_gap_figure_marks_where_a_job_turned_unstable(series_jobs):
    out, ok = series_jobs
    assert set(ok["simulator"]) == {"liggghts", "yade"}
    fig = F.draw_force_gap(ok, out)
    try:
        hollows = collections(fig, F.GID_UNSTABLE)
        assert len(hollows) == 1 and hollow(hollows[0])
        (x, y), = offsets(hollows)
        assert x == pytest.approx(12.0, abs=0.2)  # mm, at its instability gap
        assert y == pytest.approx(1000.0 * 8.0 / 12.0, rel=0.03)
        assert offsets(collections(fig, F.GID_BEYOND)) == {(8.0, 1000.0)}  # max compaction
        entries = legend_entries(fig)
        assert "hollow: flagged unstable (1 of 2 jobs)" in entries
        assert "×: dt over the timestep limit (1 of 2 jobs)" in entries
    finally:
        F._plt().close(fig)


def test_the_after_removal_figure_marks_each_series_start(series_jobs):
    out, ok = series_jobs
    fig = F.draw_after_removal(ok, out)
    try:
        for ax in fig.axes:
            hollows = collections(fig, F.GID_UNSTABLE, ax)
            assert len(hollows) == 1 and hollow(hollows[0])
            assert [x for x, _ in offsets(hollows)] == [0.0]
            assert [x for x, _ in offsets(collections(fig, F.GID_BEYOND, ax))] == [0.0]
        assert "hollow: flagged unstable (1 of 2 jobs)" in legend_entries(fig)
    finally:
        F._plt().close(fig)


def test_the_gallery_names_the_commit_of_the_code():
    from comparison.report.gallery import code_line
    from comparison.report.page import code_commits, provenance, short_commit

    a, b = "a" * 40, "b" * 40
    df = pd.DataFrame({"status": ["ok", "ok", "failed", "missing"],
                       "simulator": ["liggghts"] * 4, "git_commit": [a, a, a, None]})
    assert code_commits(df) == {a: 3}
    assert code_line(code_commits(df)) == f"commit `{a}` (all 3 finished and failed jobs)"
    mixed = df.assign(git_commit=[a, b + "+dirty", b + "+dirty", b])
    assert code_commits(mixed) == {b + "+dirty": 2, a: 1}  # the missing job ran nothing
    line = code_line(code_commits(mixed))
    assert line.startswith("more than one checkout")
    assert f"commit `{b}` with uncommitted changes (2 of 3 jobs)" in line
    assert f"commit `{a}` (1 of 3 jobs)" in line and "does not reproduce" in line
    assert code_line({}).startswith("not recorded")
    assert code_commits(df, "remeasured_by") == {}  # never re-measured
    again = df.assign(remeasured_by=[b, b, None, None])
    assert code_commits(again, "remeasured_by") == {b: 2}
    assert short_commit(b + "+dirty") == "b" * 12 + "+dirty"
    value = provenance(mixed, None).set_index("item").loc["git commit", "value"]
    assert value == f"{'a' * 12}, {'b' * 12}+dirty"  # the +dirty no longer cut off


def test_the_gallery_readme_names_the_commit_and_the_commands(tmp_path):
    from test_report import fake_results

    from comparison.campaigns.campaign import record_campaign
    from comparison.report.gallery import write_gallery

    study = load_study(STUDY)
    sel = J.select(J.expand(study), setup=[17], psd=["MP"], seed=[1], law=["linear"])
    commit = "0123456789abcdef0123456789abcdef01234567"
    for job, d, _ in J.prepare(sel, tmp_path):
        res = fake_results(job, 3000.0, 1.0, 0.2)
        res.update(git_commit=commit, stable=True)
        (d / "results.json").write_text(json.dumps(res))
    record_campaign(tmp_path, STUDY, study)
    readme = write_gallery(tmp_path, tmp_path / "gallery", "cohesion-study report D --gallery G")
    text = readme.read_text()
    assert f"- the code: commit `{commit}` (all {len(sel)} finished and failed jobs)" in text
    assert "- the campaign: `cohesion-study" in text
    assert "- this gallery: `cohesion-study report D --gallery G`" in text
    assert f"| git commit | {commit[:12]} |" in text
    # the Figure 8 analogue's caption says what its marks mean
    assert "![Figure 8 analogue" in text and "Hollow marker: a job flagged unstable" in text
    assert "re-measured" not in text
    # jobs re-measured by later code: the gallery names that code too
    later = "fedcba9876543210fedcba9876543210fedcba98"
    for path in tmp_path.glob("*/results.json"):
        res = json.loads(path.read_text())
        path.write_text(json.dumps({**res, "remeasured_by": later}))
    text = write_gallery(tmp_path, tmp_path / "gallery", "report").read_text()
    assert (f"- re-measured from the jobs' raw output (`python -m comparison.measure.remeasure`)"
            f" by commit `{later}` (all {len(sel)} finished and failed jobs)") in text
