"""Frozen-state force parity (``cohesion-study frozen``, :mod:`comparison.diagnostics.frozen`).

Pure parts directly; then real runs on a small bed: the tiny study (24 spheres of
2.1 mm in an 8 mm die) compacted in LIGGGHTS to a 3.2 mm gap (about 70 % solid:
overlaps up to a tenth of a radius, 14 spheres at the die wall, 18 at the punches),
whose ``max_compaction`` snapshot is the frozen state. The parity tolerances: per
particle |ΔF| ≤ 1e-5 of the mean contact force at rest, ≤ 1e-4 with velocities and
histories; punch, lower-punch and die forces ≤ 1e-4 relative.

``test_die_wall_forces`` measures the die wall per particle and radially (it failed,
by 4.6-22 % radially, while YADE's die was one facet per polygon side extended beyond
the side; it passes with the die as LIGGGHTS's mesh).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from tiny import tiny_study

from comparison import jobs as J
from comparison import laws, targets
from comparison.backends import RunOptions, load_setup, run_job
from comparison.cli import main as cli
from comparison.config.errors import InputError
from comparison.config.study import load_study
from comparison.diagnostics import frozen as F

GAP = 0.0032
LAWS = ("sjkr", "sjkr2", "linear")


def _jobs(root: Path, simulator: str = "liggghts") -> dict[str, Path]:
    path = tiny_study(root, [("compaction_gap: 0.004", f"compaction_gap: {GAP}")])
    jobs = J.select(J.expand(load_study(path)), setup=[17], seed=[1], simulator=[simulator])
    return {job.law: d for job, d, _ in J.prepare(jobs, root / "jobs")}


@pytest.fixture(scope="module")
def prepared(tmp_path_factory) -> dict[str, Path]:
    """The tiny study's setup-17 LIGGGHTS jobs (not run): {law: job dir}."""
    return _jobs(tmp_path_factory.mktemp("frozen_prepared"))


# ------------------------------------------------------------------ pure parts


def _state(rows: list[tuple[float, ...]], material: str = "material1") -> pd.DataFrame:
    """A state from (x, y, z, r) rows, at rest."""
    return pd.DataFrame(
        [
            {"id": k + 1, "radius": r, "density": 3000.0, "material": material,
             "x": x, "y": y, "z": z, "vx": 0.0, "vy": 0.0, "vz": 0.0,
             "wx": 0.0, "wy": 0.0, "wz": 0.0}
            for k, (x, y, z, r) in enumerate(rows)
        ]
    )[list(F.SETTLED_COLUMNS)]


def test_mean_contact_force_is_hertz(prepared):
    setup = load_setup(prepared["sjkr2"])
    m = setup["spec"]["materials"]["material1"]
    r, delta = 1e-3, 2e-5
    state = _state([(0.0, 0.0, 0.0, r), (2 * r - delta, 0.0, 0.0, r), (0.0, 0.0, 5 * r, r)])
    scale = F.mean_contact_force(state, setup)
    ystar = 1.0 / (2.0 * (1.0 - m["poisson"] ** 2) / m["young"])
    expected = 4.0 / 3.0 * ystar * math.sqrt(0.5 * r * delta) * delta
    assert scale.n_contacts == 1
    assert scale.mean_force == pytest.approx(expected, rel=1e-9)
    assert scale.max_overlap_fraction == pytest.approx(delta / r, rel=1e-9)


def test_radial_die_force_pushes_outwards():
    xy = np.array([[1e-3, 0.0], [0.0, -2e-3], [0.0, 0.0]])
    die = np.array([[-2.0, 0.5, 1.0], [0.3, 4.0, 0.0], [1.0, 1.0, 0.0]])
    assert F.radial_die_force(xy, die).tolist() == [2.0, 4.0, 0.0]


def test_compare_splits_die_particles_and_checks_tolerances():
    state = _state([(0.0, 0.0, 1e-3, 1e-3), (3e-3, 0.0, 1e-3, 1e-3)])
    ids = state["id"]
    zero = np.zeros((2, 6))

    def frame(values: np.ndarray) -> pd.DataFrame:
        return pd.DataFrame(values, columns=F.FORCE_COLUMNS, index=ids)

    lig = zero.copy()
    lig[:, 2] = [10.0, 20.0]
    yade = lig.copy()
    yade[0, 2] += 1e-6  # particle 1: away from the die, 1e-7 of the mean force
    yade[1, 0] -= 5.0  # particle 2: the YADE die pushes 5 N harder
    lig_nodie, yade_nodie = lig.copy(), yade.copy()
    lig_nodie[1, 0] += 1.0  # LIGGGHTS's die force on particle 2: -1 N along x
    yade_nodie[1, 0] += 6.0  # YADE's: -6 N
    forces = {"yade": frame(yade), "liggghts": frame(lig), "yade_nodie": frame(yade_nodie),
              "liggghts_nodie": frame(lig_nodie)}
    walls = {"yade": {"punch_force": 100.0, "lower_punch_force": 90.0},
             "liggghts": {"punch_force": 100.1, "lower_punch_force": 90.0 + 9e-4}}
    summary, out = F.compare(state, forces, walls, 10.0, 1e-5)
    assert out["at_die"].tolist() == [False, True]
    assert summary["particles"]["away_from_die"]["max_dF"] == pytest.approx(1e-6)
    assert summary["particles"]["at_die"]["max_dF_relative"] == pytest.approx(0.5)
    die = summary["walls"]["die_radial_force"]
    assert (die["yade"], die["liggghts"]) == pytest.approx((6.0, 1.0))
    assert die["relative_difference"] == pytest.approx(5.0)
    checks = summary["checks"]
    assert checks["particles_away_from_die"]["passed"]
    assert not checks["particles_at_die"]["passed"]
    assert not checks["punch_force"]["passed"]  # 1e-3 relative
    assert checks["lower_punch_force"]["passed"]  # 1e-5 relative
    assert not checks["die_radial_force"]["passed"]
    assert not summary["passed"]


def test_check_gap_refuses_a_state_above_the_punch():
    state = _state([(0.0, 0.0, 1e-3, 1e-3), (0.0, 0.0, 4e-3, 1e-3)])
    F.check_gap(state, 4.5e-3, 8e-3)
    with pytest.raises(InputError, match=r"particle 2 .* outside the die"):
        F.check_gap(state, 3.5e-3, 8e-3)
    with pytest.raises(InputError, match="outside the die"):
        F.check_gap(_state([(3.9e-3, 1e-3, 1e-3, 1e-3)]), 4.5e-3, 8e-3)


def test_frozen_state_zeroes_velocities_only_without_the_flag():
    state = _state([(0.0, 0.0, 1e-3, 1e-3)])
    state.loc[0, ["vx", "wz"]] = [0.1, 5.0]
    assert F.frozen_state(state, True)[["vx", "wz"]].iloc[0].tolist() == [0.1, 5.0]
    assert F.frozen_state(state, False)[["vx", "wz"]].iloc[0].tolist() == [0.0, 0.0]


def test_liggghts_deck_is_the_compaction_deck_frozen(prepared):
    from comparison.liggghts import io as LIO
    from comparison.liggghts import render as R
    from comparison.liggghts.plan import plan

    setup = load_setup(prepared["sjkr2"])
    atoms = LIO.atoms_from_particles(prepared["sjkr2"] / J.PARTICLE_FILE, setup)
    deck = F.liggghts_files(setup, atoms, GAP, 7, die=True)[R.DECK]
    full = R.render(setup, plan(setup, "from_settled"), atoms)[R.DECK]
    assert R.mapping(setup).pair_style() in deck and R.mapping(setup).pair_style() in full
    assert "fix             gravity" in full and "gravity" not in deck.split("timestep")[1]
    assert "unfix           integrate\nrun             7\n" in deck
    assert "move 0.0 0.0 -0.0068000000000000005 stress on reference_point 0.0 0.0 0.0032" in deck
    assert "meshes matrix lower_punch upper_punch" in deck
    nodie = F.liggghts_files(setup, atoms, GAP, 1, die=False)[R.DECK]
    assert "meshes lower_punch upper_punch" in nodie and "meshes matrix" not in nodie


def test_bad_input_exits_2(prepared, tmp_path, capsys):
    job = prepared["sjkr2"]
    assert cli(["frozen", str(job), "--gap", "0.005", "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "no snapshot at gap 0.005 m" in err and "0.0032 m (max_compaction)" in err
    assert cli(["frozen", str(job), "--gap", str(GAP), "--out", str(tmp_path / "b")]) == 2
    assert "snapshot_max_compaction.csv" in capsys.readouterr().err  # the job has not run
    bad = tmp_path / "bad.csv"
    bad.write_text("id,x,y,z\n1,0,0,0\n")
    args = ["frozen", str(job), "--gap", str(GAP), "--state", str(bad), "--out", str(tmp_path)]
    assert cli(args) == 2
    assert "state lacks columns" in capsys.readouterr().err
    assert not (tmp_path / F.FROZEN_JSON).exists()
    with pytest.raises(InputError, match="not a prepared job"):
        F.run(tmp_path, tmp_path / "c", F.Options(gap=GAP))


# ------------------------------------------------------------------ real runs


@pytest.fixture(scope="module")
def compacted(tmp_path_factory) -> dict[str, Path]:
    """The LIGGGHTS jobs run: each has raw/snapshot_max_compaction.csv at GAP."""
    jobs = _jobs(tmp_path_factory.mktemp("frozen_runs"))
    for law, d in jobs.items():
        res = run_job(d, RunOptions())
        assert res["status"] == "ok", (law, res.get("failure_reason"))
    return jobs


@pytest.fixture(scope="module")
def at_rest(compacted, tmp_path_factory) -> dict[str, dict]:
    """frozen at GAP from each job's own snapshot, velocities zero: {law: frozen.json}.

    The linear job's goes through the command line (exit 0 or 1 by the checks).
    """
    out = {}
    for law, d in compacted.items():
        target = tmp_path_factory.mktemp(f"rest_{law}")
        if law == "linear":
            code = cli(["frozen", str(d), "--gap", str(GAP), "--out", str(target)])
        else:
            F.run(d, target, F.Options(gap=GAP))
        out[law] = json.loads((target / F.FROZEN_JSON).read_text())
        out[law]["_dir"] = str(target)
        if law == "linear":
            out[law]["_exit"] = code
    return out


def _spinning_state(job: Path, path: Path, amplitude: float) -> Path:
    """The job's snapshot with its velocities and random spins (±amplitude rad/s)."""
    state, _ = F.snapshot_state(job, load_setup(job), GAP)
    rng = np.random.default_rng(8)
    for c in ("wx", "wy", "wz"):
        state[c] = amplitude * rng.uniform(-1.0, 1.0, len(state))
    path.write_text(F.state_csv(state))
    return path


def _frozen(job: Path, target: Path, gap: float = GAP, **options: object) -> dict:
    F.run(job, target, F.Options(gap=gap, **options))  # type: ignore[arg-type]
    report = json.loads((target / F.FROZEN_JSON).read_text())
    report["_dir"] = str(target)
    return report


@pytest.fixture(scope="module")
def moving(compacted, tmp_path_factory) -> dict[str, dict]:
    """Velocities and histories from each job's snapshot (no spins: snapshots have none).

    Plus ``sjkr2_first_step``: one step (every contact new) with spins of ±30 rad/s.
    """
    out = {}
    for law, d in compacted.items():
        out[law] = _frozen(d, tmp_path_factory.mktemp(f"moving_{law}"), velocities=True,
                           histories=True)
    target = tmp_path_factory.mktemp("first_step")
    state = _spinning_state(compacted["sjkr2"], target / "spinning.csv", 30.0)
    out["sjkr2_first_step"] = _frozen(compacted["sjkr2"], target, velocities=True, state=state)
    return out


@pytest.fixture(scope="module")
def spinning(compacted, tmp_path_factory) -> dict[float, dict]:
    """sjkr2 with velocities, histories and spins of ±15 and ±30 rad/s: {amplitude: report}."""
    out = {}
    for amplitude in (15.0, 30.0):
        target = tmp_path_factory.mktemp(f"spinning_{amplitude:g}")
        state = _spinning_state(compacted["sjkr2"], target / "spinning.csv", amplitude)
        out[amplitude] = _frozen(
            compacted["sjkr2"], target, velocities=True, histories=True, state=state
        )
    return out


def _describe(report: dict) -> str:
    p, w = report["particles"], report["walls"]
    return json.dumps({"particles": p, "walls": w}, indent=1)


@pytest.mark.yade
@pytest.mark.liggghts
@pytest.mark.parametrize("law", LAWS)
def test_at_rest_particles_and_punches_agree(at_rest, law):
    r = at_rest[law]
    assert r["steps"] == 1 and not r["velocities"]
    # the bed: squeezed (overlaps of several percent of a radius), at the die and punches
    assert r["max_overlap_fraction"] > 0.05 and r["n_sphere_contacts"] >= 40
    assert r["particles"]["at_die"]["n"] >= 8 and r["particles"]["away_from_die"]["n"] >= 5
    assert r["punch_z"]["yade"] == pytest.approx(GAP, rel=1e-14)
    assert r["punch_z"]["liggghts"] == pytest.approx(GAP, rel=1e-14)
    tol = targets.FROZEN["particles_at_rest"]
    away = r["particles"]["away_from_die"]
    assert away["max_dF_relative"] <= tol, _describe(r)
    assert away["max_dT_relative"] <= tol, _describe(r)
    for key in ("punch_force", "lower_punch_force"):
        w = r["walls"][key]
        assert w["liggghts"] > 10.0, _describe(r)
        assert w["relative_difference"] <= targets.FROZEN["walls"], _describe(r)


@pytest.mark.yade
@pytest.mark.liggghts
@pytest.mark.parametrize("code", ["yade", "liggghts"])
def test_forces_balance(at_rest, code):
    """Σ F_z over the particles = −punch + lower punch − die axial: the wall measures are whole."""
    r = at_rest["sjkr2"]
    frame = pd.read_csv(Path(r["_dir"]) / F.PARTICLES_CSV)
    w = r["walls"]
    total = frame[f"fz_{code}"].sum()
    expected = (
        -w["punch_force"][code] + w["lower_punch_force"][code] - w["die_axial_force"][code]
    )
    assert total == pytest.approx(expected, abs=1e-9 * w["punch_force"][code])
    assert frame[f"die_radial_{code}"].sum() == pytest.approx(w["die_radial_force"][code])
    assert (frame.loc[~frame["at_die"], f"die_radial_{code}"] == 0.0).all()


@pytest.mark.yade
@pytest.mark.liggghts
@pytest.mark.parametrize("law", [*LAWS, "sjkr2_first_step"])
def test_moving_particles_and_punches_agree(moving, law):
    r = moving[law]
    assert r["velocities"] and r["steps"] == (1 if law.endswith("first_step") else F.HISTORY_STEPS)
    tol = targets.FROZEN["particles_moving"]
    away = r["particles"]["away_from_die"]
    assert away["max_dF_relative"] <= tol, _describe(r)
    assert away["max_dT_relative"] <= tol, _describe(r)
    for key in ("punch_force", "lower_punch_force"):
        assert r["walls"][key]["relative_difference"] <= targets.FROZEN["walls"], _describe(r)


@pytest.mark.yade
@pytest.mark.liggghts
def test_velocities_and_histories_change_the_forces(at_rest, moving):
    """The moving cases test something: damping, v_t·dt and 50 steps of history count."""

    def forces(report: dict) -> pd.DataFrame:
        frame = pd.read_csv(Path(report["_dir"]) / F.PARTICLES_CSV).set_index("id")
        return frame[["fx_liggghts", "fy_liggghts", "fz_liggghts"]]

    rest = forces(at_rest["sjkr2"])
    scale = at_rest["sjkr2"]["mean_contact_force"]

    def change(report: dict) -> float:
        d = forces(report).loc[rest.index].to_numpy() - rest.to_numpy()
        return float(np.linalg.norm(d, axis=1).max() / scale)

    assert change(moving["sjkr2_first_step"]) > 1e-3  # damping and v_t·dt
    assert change(moving["sjkr2"]) > 1e-2  # 50 steps of history


@pytest.mark.yade
@pytest.mark.liggghts
def test_spinning_histories_turn_in_yade_only(spinning, moving):
    """A measured difference: YADE turns a contact's shear history with the contact's twist.

    YADE's ScGeom::rotate turns it about the normal by dt·n·(ω1 + ω2)/2 every step;
    LIGGGHTS 3.8 only adds v_t·dt and projects it onto the tangent plane
    (tangential_model_history.h). With frozen positions the difference grows with the
    spin: linear in it, and absent without spin or without history.
    """
    d15, d30 = (spinning[a]["particles"]["away_from_die"]["max_dF"] for a in (15.0, 30.0))
    none = moving["sjkr2"]["particles"]["away_from_die"]["max_dF"]
    first = moving["sjkr2_first_step"]["particles"]["away_from_die"]["max_dF"]
    assert d30 > 20.0 * max(none, first), (d15, d30, none, first)
    assert 1.7 < d30 / d15 < 2.3, (d15, d30)


@pytest.mark.yade
@pytest.mark.liggghts
def test_die_wall_forces(at_rest, moving):
    """Die-wall forces per particle and the radial die force, at rest and moving."""
    failures = []
    for name, r, tol in (
        ("at rest", at_rest["sjkr2"], targets.FROZEN["particles_at_rest"]),
        ("moving", moving["sjkr2"], targets.FROZEN["particles_moving"]),
    ):
        at_die = r["particles"]["at_die"]["max_dF_relative"]
        radial = r["walls"]["die_radial_force"]
        if at_die > tol:
            failures.append(f"{name}: max |dF| at the die {at_die:.3g} of the mean force")
        if radial["relative_difference"] > targets.FROZEN["walls"]:
            failures.append(
                f"{name}: radial die force YADE {radial['yade']:.6g} N, LIGGGHTS "
                f"{radial['liggghts']:.6g} N ({radial['relative_difference']:.3g} relative)"
            )
    assert not failures, "; ".join(failures)


@pytest.mark.yade
@pytest.mark.liggghts
def test_state_from_a_yade_run(tmp_path):
    """The state may come from either code's run: here YADE's own max_compaction snapshot."""
    job = _jobs(tmp_path, simulator="yade")["sjkr2"]
    res = run_job(job, RunOptions())
    assert res["status"] == "ok", res.get("failure_reason")
    for velocities, tol in ((False, "particles_at_rest"), (True, "particles_moving")):
        r = _frozen(job, tmp_path / f"v{velocities:d}", velocities=velocities, histories=velocities)
        assert r["state"].endswith("snapshot_max_compaction.csv")
        assert r["particles"]["at_die"]["n"] >= 5 and r["particles"]["away_from_die"]["n"] >= 5
        worst = r["particles"]["away_from_die"]["max_dF_relative"]
        assert worst <= targets.FROZEN[tol], _describe(r)
        for key in ("punch_force", "lower_punch_force"):
            assert r["walls"][key]["relative_difference"] <= targets.FROZEN["walls"], _describe(r)


@pytest.mark.yade
@pytest.mark.liggghts
def test_cli_writes_both_files_and_exits_by_the_checks(at_rest):
    report = at_rest["linear"]
    assert report["_exit"] == (0 if report["passed"] else 1)
    frame = pd.read_csv(Path(report["_dir"]) / F.PARTICLES_CSV)
    assert len(frame) == report["n_particles"] == 24
    assert {"dF", "dT", "at_die", "fx_yade", "tz_liggghts", "die_radial_yade"} <= set(frame)
    assert (Path(report["_dir"]) / F.STATE_FILE).is_file()


@pytest.mark.yade
@pytest.mark.liggghts
def test_separating_contact_keeps_its_shear_force_in_both_codes(prepared, tmp_path):
    """A tensile (separating) contact's shear force, once the one difference left.

    Two spheres in the middle of the die, barely overlapping and flying apart, so that
    Hertz + damping is negative. With ``clip_normal_force`` false both codes cap the
    shear force at μ|F_HM − F_coh| with the unclipped F_HM (the per-contact callback
    could only give YADE's cap, tan φ times its clipped normal force, i.e. 0).
    """
    job = prepared["sjkr2"]
    setup = load_setup(job)
    spec = setup["spec"]
    assert spec["interactions"]["clip_normal_force"] is False
    r, delta = 1.05e-3, 2e-6
    state = _state([(0.0, 0.0, 3e-3, r), (0.0, 0.0, 3e-3 + 2 * r - delta, r)])
    state.loc[1, ["vx", "vz"]] = [0.5, 1.0]  # sphere 2 leaves upwards and slides along x
    m = spec["materials"]["material1"]
    mass = 3000.0 * 4.0 / 3.0 * math.pi * r**3
    fhm = laws.hertz_normal_force(
        delta, -1.0, laws.effective_young(m["young"], m["poisson"]), 0.5 * r, 0.5 * mass,
        spec["interactions"]["restitution"],
    )
    assert fhm < 0.0  # the contact is tensile
    path = tmp_path / "separating.csv"
    path.write_text(F.state_csv(state))
    report = _frozen(job, tmp_path / "out", gap=8e-3, velocities=True, state=path)
    frame = pd.read_csv(Path(report["_dir"]) / F.PARTICLES_CSV).set_index("id")
    fy = frame.loc[2, ["fx_yade", "fy_yade", "fz_yade"]].to_numpy(float)
    fl = frame.loc[2, ["fx_liggghts", "fy_liggghts", "fz_liggghts"]].to_numpy(float)
    assert fl[2] == pytest.approx(fy[2], rel=1e-9)  # the normal force (along z) agrees
    assert abs(fl[0]) > 0.05 * abs(fl[2])  # a shear force, against the sliding
    assert fl[0] < 0.0
    assert fy[0] == pytest.approx(fl[0], rel=1e-9)  # the same in YADE
