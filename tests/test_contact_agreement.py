"""YADE and LIGGGHTS agree contact by contact, for every law.

For each law in ``laws.LAW_NAMES`` x {sphere-sphere, sphere-wall} x {head-on,
oblique with spin} x e in {0.9, 0.2} (40 cases) both simulators run the same
scenario file through :func:`comparison.contact.runner.run_contact`; the normal-
and tangential-force histories are compared row by row (the rows are the same
times, t = i·output_interval, in both codes). Eight more cases, the four
cohesive laws x {head-on, oblique} against a wall *with* wall cohesion (e =
0.9), set the scenario's optional ``wall_cohesion: true``; ten more, every law x
{sphere-sphere, sphere-wall} oblique at e = 0.2, set ``clip_normal_force: true``
(both codes clip the Hertz + damping force at >= 0). The rest run unclipped, the
scenario default (LIGGGHTS 3.8's default; YADE's callback adds back the part its
Mindlin clips).

Scenario: the 2018 study's MP spheres (r = 1.05 mm, E = 2.5e8 Pa, nu 0.25, rho
3500) at ±0.25 m/s (sphere-wall: 0.25 m/s; oblique: plus 0.3 m/s relative
tangential speed and 300 rad/s of spin), mu = 0.3, and a *small* cohesion
energy density k = 3e5 J/m³ (a tenth of the study's) so that the cohesion force
is a visible 7-16 % of the peak force and the spheres still rebound; dt = 2e-7 s
(~1 % of the Rayleigh time), 800 steps, 400 rows. The wall is of the same
material; cohesion is off on walls by default (both backends), so the five plain
sphere-wall laws differ only by their friction cap, which without cohesion is
the same.

The scenarios run with a study's interaction switches and their defaults
(``yade_secant_shear: true``: LIGGGHTS's shear history in YADE's callback; a wall is
a study's LIGGGHTS mesh wall, computed by the callback): YADE computes every term as
LIGGGHTS does, and the histories agree to rounding. Measured 2026-12-25 (2 cores
under load, ~4.7 min for the module), max |ΔF| / peak |F_n|; ``test_report`` prints
each case:

* Normal force: <= 5.6e-12 at e = 0.9, <= 7.3e-11 at e = 0.2 (clipped or not);
  sphere-wall 0 (the CSV's 10 digits), head-on <= 5.6e-14. Overlap <= 7.6e-11.
* Tangential force: <= 8.9e-10 at e = 0.9, <= 2.6e-9 at e = 0.2; both codes start
  sliding in the same row; spin <= 1.0e-9.

Before the scenarios took the study's switches (YADE's own incremental history,
YADE's own facets against a wall) the tangential force differed by 1.7-5.3e-2 at
e = 0.9 and by 0.34-0.39 (sphere-sphere) and 0.97 (sphere-wall) at e = 0.2, the
spin by up to 0.17. The cause is the stick -> slide onset at first touch. Both
codes check only the *elastic* shear force against the cap and add tangential
damping while sticking, so a contact that first touches while sliding fast carries
several times mu |F_n| until its elastic force reaches the cap. YADE's Mindlin adds
−k_s(δ_n)·Δu_n each step (tangent stiffness, incremental), LIGGGHTS multiplies the
accumulated Δu by k_t(δ_n) (secant): with k ∝ sqrt(δ) and δ growing from 0 the
secant force is 1.5-2x larger, so LIGGGHTS starts sliding first and in between
carries the cap where YADE carries elastic + damping.
:func:`test_oblique_wall_onset_is_secant_vs_incremental_shear` checks this step by
step on the shipped wall example with YADE's own rules, and
:func:`test_the_shear_history_rule_is_the_tangential_difference` shows LIGGGHTS's
history in YADE removing it; with ``yade_secant_shear: false`` the report of a run
names the term (:func:`test_oblique_spinning_impact_at_e02_agrees_with_the_defaults`).

Large overlaps and the shipped examples (every ``configs/contact/*.yaml``, run in
both codes as ``cohesion-study contact`` runs them): see
:data:`EXAMPLE_TOLERANCE` and the tests at the end; every example agrees within 2 %
of the peak of each force component (:data:`PARITY`). At δ/r = 0.3, sticking with
spin (``large_overlap_spin_sphere_sphere``), YADE with LIGGGHTS's kinematics
(``avoidGranularRatcheting=False``) agrees to 6.6e-10 of the peak tangential force
and 1.9e-8 in the spins; YADE's default kinematics would differ by 14 %.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from comparison import laws
from comparison.contact.runner import run_contact, run_contacts
from comparison.contact.scenario import Scenario, SphereBody, load_scenario
from comparison.liggghts import contact as liggghts_contact
from comparison.simulators import run_yade
from comparison.yade_backend import contact as yade_backend

ROOT = Path(__file__).resolve().parent.parent

R = 1.05e-3
K = 3e5
MU = 0.3
MP = {"young": 2.5e8, "poisson": 0.25, "density": 3500.0}
GEOMETRIES = ("sphere-sphere", "sphere-wall")
MOTIONS = ("head-on", "oblique")
#: e = 0.9 and the study's e = 0.2.
RESTITUTIONS = (0.9, 0.2)
#: Sphere-wall with wall cohesion on (the scenario's ``wall_cohesion: true``).
WALL_COHESION = "sphere-wall+cohesion"
COHESIVE = ("sjkr", "sjkr2", "sjkr2_paper", "linear")


@dataclass(frozen=True)
class Case:
    """One scenario of the module: law, geometry, motion, restitution, clipping."""

    law: str
    geometry: str
    motion: str
    e: float
    clip: bool = False

    @property
    def id(self) -> str:
        clip = "-clip" if self.clip else ""
        return f"{self.law}-{self.geometry}-{self.motion}-e{self.e}{clip}"


#: every law x geometry x motion, at both restitutions, unclipped (the default): 40
CASES = [
    Case(law, g, m, e)
    for e in RESTITUTIONS
    for law, g, m in itertools.product(laws.LAW_NAMES, GEOMETRIES, MOTIONS)
]
#: the cohesive laws against a wall with wall cohesion, e = 0.9: 8
WALL_COHESION_CASES = [Case(law, WALL_COHESION, m, 0.9) for law in COHESIVE for m in MOTIONS]
#: ``clip_normal_force: true`` in both codes, oblique, e = 0.2 (where clipping matters): 10
CLIP_CASES = [Case(law, g, "oblique", 0.2, clip=True) for law in laws.LAW_NAMES for g in GEOMETRIES]
ALL_CASES = CASES + WALL_COHESION_CASES + CLIP_CASES
CASE_IDS = [c.id for c in ALL_CASES]

#: Asserted max |ΔF| / peak |F_n| per quantity and restitution: the measured worst
#: case over the cases (in brackets), rounded up; e = 0.2 includes the clipped cases.
#: ``test_report`` prints every case.
TOLERANCE = {
    0.9: {
        "normal": 3e-11,  # [5.6e-12] oblique sphere-sphere; walls 0, head-on <= 5.6e-14
        "overlap": 3e-10,  # [7.6e-11] of the max overlap
        "tangential": 5e-9,  # [8.9e-10]
        "tangential_core": 5e-9,  # [8.9e-10] F_HM > 20 % of peak
        "tangential_sliding": 3e-11,  # [5.6e-12] both codes sliding: at the same cap
        "spin": 5e-9,  # [1.0e-9] max |Δω1| / max |ω1|
    },
    0.2: {
        "normal": 3e-10,  # [7.3e-11] oblique sphere-sphere; walls 0
        "overlap": 1e-10,  # [1.2e-11]
        "tangential": 1e-8,  # [2.6e-9]
        "tangential_core": 1e-8,  # [2.6e-9]
        "tangential_sliding": 3e-11,  # [7.3e-12]
        "spin": 3e-9,  # [6.3e-10]
    },
}
#: Head-on (no tangential force): the normal force and overlap agree to rounding.
HEAD_ON_TOLERANCE = {"normal": 3e-13, "overlap": 1e-12}  # [5.6e-14, 0]
#: Rows where the Hertz–Mindlin force exceeds this fraction of the peak (and that are
#: past the first ``ONSET_ROWS`` contact rows) are the contact's "core".
CORE_FRACTION = 0.2
ONSET_ROWS = 3


def scenario_doc(case: Case) -> dict:
    """The scenario file content of one case (keys exactly as the schema)."""
    extra = {"wall_cohesion": True} if case.geometry == WALL_COHESION else {}
    gap = 2e-6
    oblique = case.motion == "oblique"
    if case.geometry == "sphere-sphere":  # sphere-wall and sphere-wall+cohesion: the wall case
        v = [0.25, 0.15 if oblique else 0.0, 0.0]
        bodies = [
            {"shape": "sphere", "radius": R, "material": "mp", "position": [-R - gap, 0.0, 0.0],
             "velocity": v, "angular_velocity": [0.0, 0.0, 300.0 if oblique else 0.0]},
            {"shape": "sphere", "radius": R, "material": "mp", "position": [R + gap, 0.0, 0.0],
             "velocity": [-c for c in v], "angular_velocity": [0.0, 0.0, 0.0]},
        ]  # fmt: skip
    else:
        bodies = [
            {"shape": "sphere", "radius": R, "material": "mp", "position": [0.0, 0.0, R + gap],
             "velocity": [0.2 if oblique else 0.0, 0.0, -0.25],
             "angular_velocity": [0.0, -300.0 if oblique else 0.0, 0.0]},
            {"shape": "wall", "material": "mp", "point": [0.0, 0.0, 0.0],
             "normal": [0.0, 0.0, 1.0]},
        ]  # fmt: skip
    return {
        "law": case.law,
        "friction_cap": None,
        "dt": 2e-7,
        "duration": 1.6e-4,
        "output_interval": 4e-7,
        "restitution": case.e,
        "friction": MU,
        "cohesion_energy_density": K,
        "gravity": [0.0, 0.0, 0.0],
        "materials": {"mp": MP},
        "bodies": bodies,
        "clip_normal_force": case.clip,
        **extra,
    }


@dataclass(frozen=True)
class Comparison:
    """max |Δ| / peak |F_n| of one case (overlap: / max overlap); see :func:`compare`."""

    peak: float
    normal: float
    tangential: float
    tangential_core: float
    tangential_sliding: float
    sliding_rows: int
    overlap: float
    spin: float
    #: first contact row at the cap in LIGGGHTS and in YADE (-1: never)
    onset_liggghts: int = -1
    onset_yade: int = -1


def _hertz_part(case: Case, frame: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """(F_HM, F_coh): the Hertz+damping normal force and the cohesion force of each row."""
    ov = frame["overlap"].to_numpy()
    if case.geometry == "sphere-sphere":
        f_coh = np.where(ov > 0, laws.cohesion_force(case.law, K, ov, R, R), 0.0)
    elif case.geometry == WALL_COHESION:
        f_coh = np.where(ov > 0, laws.cohesion_force(case.law, K, ov, R), 0.0)
    else:
        f_coh = np.zeros(len(ov))  # no cohesion on walls
    return frame["normal_force"].to_numpy() + f_coh, f_coh


def compare(case: Case, yade: pd.DataFrame, lig: pd.DataFrame) -> Comparison:
    """Row-by-row differences of the two histories (same times).

    ``tangential_core`` looks only at rows where both codes' Hertz–Mindlin force
    exceeds :data:`CORE_FRACTION` of the peak, past the first :data:`ONSET_ROWS`
    contact rows; ``tangential_sliding`` at the core rows where both codes slide
    (tangential force at their cap); ``spin`` is max |Δω1| / max |ω1| (0 head-on).
    """
    assert len(yade) == len(lig), "both codes must write the same rows"
    np.testing.assert_allclose(yade["time"], lig["time"], rtol=1e-12, atol=1e-18)
    peak = float(lig["normal_force"].abs().max())
    touching = lig["overlap"].to_numpy() > 0
    hm_l, coh_l = _hertz_part(case, lig)
    hm_y, coh_y = _hertz_part(case, yade)
    fn_l = lig["normal_force"].to_numpy()
    fn_y = yade["normal_force"].to_numpy()
    ft_l = lig["tangential_force"].to_numpy()
    ft_y = yade["tangential_force"].to_numpy()
    dft = np.abs(ft_y - ft_l) / peak
    rows = np.flatnonzero(touching)
    core = np.zeros(len(lig), dtype=bool)
    if rows.size > ONSET_ROWS:
        core[rows[ONSET_ROWS] :] = True
    core &= (hm_l > CORE_FRACTION * peak) & (hm_y > CORE_FRACTION * peak)
    cap = laws.resolve_cap(case.law, None)
    with np.errstate(divide="ignore", invalid="ignore"):
        # at the cap (not above it: a sticking contact's damping can exceed the cap)
        slide_l = np.abs(ft_l / laws.coulomb_cap(MU, hm_l, coh_l, cap) - 1.0) < 1e-6
        slide_y = np.abs(ft_y / laws.coulomb_cap(MU, hm_y, coh_y, cap) - 1.0) < 1e-6
    sliding = core & slide_l & slide_y
    first_l, first_y = (np.flatnonzero(touching & sl) for sl in (slide_l, slide_y))
    d_ov = np.max(np.abs(yade["overlap"].to_numpy() - lig["overlap"].to_numpy()))
    w = ["wx1", "wy1", "wz1"]
    w_l, w_y = lig[w].to_numpy(), yade[w].to_numpy()
    w_max = float(np.linalg.norm(w_l, axis=1).max())
    spin = float(np.linalg.norm(w_y - w_l, axis=1).max() / w_max) if w_max > 0 else 0.0
    return Comparison(
        peak=peak,
        normal=float(np.max(np.abs(fn_y - fn_l)) / peak),
        tangential=float(dft.max()),
        tangential_core=float(dft[core].max()) if core.any() else 0.0,
        tangential_sliding=float(dft[sliding].max()) if sliding.any() else 0.0,
        sliding_rows=int(sliding.sum()),
        overlap=float(d_ov / lig["overlap"].max()),
        spin=spin,
        onset_liggghts=int(first_l[0]) if first_l.size else -1,
        onset_yade=int(first_y[0]) if first_y.size else -1,
    )


def _run_all(root: Path, jobs: list[tuple[object, str, Path, Path]]) -> dict:
    """Run ``(key, simulator, scenario file, out dir)`` jobs two at a time (one per core):
    the YADE ones in one process (``run_contacts``, as ``cohesion-study contact`` runs
    several files), each LIGGGHTS one in its own.

    Returns ``{key: {simulator: contact.csv frame or the exception}}``.
    """
    yade = [job for job in jobs if job[1] == "yade"]

    def frame(got):
        return got if isinstance(got, Exception) else pd.read_csv(got)

    def run_yade_batch():
        got = run_contacts([(path, out) for _, _, path, out in yade], "yade")
        return [(key, "yade", frame(g)) for (key, _, _, _), g in zip(yade, got, strict=True)]

    def run(job):
        key, sim, path, out = job
        try:
            return key, sim, pd.read_csv(run_contact(path, sim, out))
        except Exception as err:  # reported by the test of that case
            return key, sim, err

    frames: dict = {}
    with ThreadPoolExecutor(max_workers=2) as pool:
        batch = pool.submit(run_yade_batch)
        done = list(pool.map(run, [job for job in jobs if job[1] != "yade"]))
        for key, sim, value in batch.result() + done:
            frames.setdefault(key, {})[sim] = value
    return frames


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> dict:
    """Run every case in both codes; value: frames or the error."""
    root = tmp_path_factory.mktemp("agreement")
    jobs = []
    for case in ALL_CASES:
        folder = root / case.id
        folder.mkdir()
        path = folder / "scenario.yaml"
        path.write_text(yaml.safe_dump(scenario_doc(case), sort_keys=False))
        for sim in ("yade", "liggghts"):
            jobs.append((case, sim, path, folder / sim))
    return _run_all(root, jobs)


def _frames(results, case) -> tuple[pd.DataFrame, pd.DataFrame]:
    got = results[case]
    for sim in ("yade", "liggghts"):
        if isinstance(got[sim], BaseException):
            raise got[sim]
    return got["yade"], got["liggghts"]


@pytest.mark.yade
@pytest.mark.liggghts
@pytest.mark.parametrize("case", ALL_CASES, ids=CASE_IDS)
def test_force_histories_agree(case, results):
    yade, lig = _frames(results, case)
    c = compare(case, yade, lig)
    for name, tol in TOLERANCE[case.e].items():
        assert getattr(c, name) <= tol, (name, c)
    if case.motion == "head-on":
        for name, tol in HEAD_ON_TOLERANCE.items():
            assert getattr(c, name) <= tol, (name, c)
        assert lig["tangential_force"].max() < 1e-9 * c.peak
        assert yade["tangential_force"].max() < 1e-6 * c.peak
    else:
        # the secant shear force reaches the cap first: LIGGGHTS starts sliding first
        assert 0 < c.onset_liggghts <= c.onset_yade, c
        if case.geometry != "sphere-sphere" or case.e == 0.9:  # the cap comparison exists
            assert c.sliding_rows > (100 if case.geometry != "sphere-sphere" else 50)
    if case.geometry == WALL_COHESION:  # the wall's cohesion is a visible part of the force
        assert laws.cohesion_force(case.law, K, lig["overlap"].max(), R) > 0.03 * c.peak
    # unclipped, LIGGGHTS's viscous tail makes the force attractive; clipped it stays >= -F_coh
    hm_l = _hertz_part(case, lig)[0]
    if case.clip:
        assert hm_l.min() >= -1e-9 * c.peak  # to the rounding of F_coh from the CSV
    elif case.geometry != WALL_COHESION:
        assert hm_l.min() < -0.01 * c.peak


@pytest.mark.yade
@pytest.mark.liggghts
def test_cohesion_is_a_visible_fraction(results):
    """The scenario is chosen so that cohesion matters: 5-25 % of the peak force."""
    for e in RESTITUTIONS:
        for law in COHESIVE:
            _, lig = _frames(results, Case(law, "sphere-sphere", "head-on", e))
            ov = lig["overlap"].max()
            frac = laws.cohesion_force(law, K, ov, R, R) / lig["normal_force"].max()
            assert 0.05 < frac < 0.25, (law, e, frac)


@pytest.mark.yade
@pytest.mark.liggghts
def test_clipping_matters_at_e_02(results):
    """The clipped and unclipped runs differ visibly (the key is not a no-op in either code)."""
    for sim in ("yade", "liggghts"):
        for g in GEOMETRIES:
            a = results[Case("sjkr2", g, "oblique", 0.2)][sim]
            b = results[Case("sjkr2", g, "oblique", 0.2, clip=True)][sim]
            peak = float(a["normal_force"].max())
            assert np.max(np.abs(a["normal_force"] - b["normal_force"])) > 0.05 * peak, (sim, g)


@pytest.mark.yade
@pytest.mark.liggghts
def test_report(results, capsys):
    """Print the agreement table (always shown, also without ``-s``)."""
    rows = []
    for case in ALL_CASES:
        try:
            yade, lig = _frames(results, case)
        except Exception as err:
            rows.append(f"{case.id:48s} failed: {err}")
            continue
        c = compare(case, yade, lig)
        rows.append(
            f"{case.id:48s} {c.peak:6.4f} N  Fn {c.normal:.1e}  Ft {c.tangential:.1e}  "
            f"Ft(core) {c.tangential_core:.1e}  "
            f"Ft(sliding, {c.sliding_rows:3d} rows) {c.tangential_sliding:.1e}  "
            f"overlap {c.overlap:.1e}  spin {c.spin:.1e}  "
            f"slides from row {c.onset_liggghts} (LIGGGHTS) / {c.onset_yade} (YADE)"
        )
    with capsys.disabled():
        print("\nYADE vs LIGGGHTS: max |dF| / peak |Fn|\n" + "\n".join(rows))
    assert not [r for r in rows if " failed: " in r]


def test_scenario_docs_are_valid(tmp_path):
    assert len(CASES) == 40 and len(ALL_CASES) == 58
    for case in ALL_CASES:
        path = tmp_path / (case.id + ".yaml")
        path.write_text(yaml.safe_dump(scenario_doc(case), sort_keys=False))
        s = load_scenario(path)
        assert s.law == case.law and round(s.duration / s.dt) == 800
        assert (s.restitution, s.clip_normal_force) == (case.e, case.clip)


# ------------------------------------------------------------------ the shipped examples

EXAMPLES = sorted((ROOT / "configs" / "contact").glob("*.yaml"))
LARGE = ROOT / "configs" / "contact" / "large_overlap_spin_sphere_sphere.yaml"
ONSET = ROOT / "configs" / "contact" / "oblique_spin_sphere_wall.yaml"

#: Asserted per example and quantity (see :func:`example_differences`): the measured
#: value in brackets, rounded up.
EXAMPLE_TOLERANCE: dict[str, dict[str, float]] = {
    "cohesive_pair_at_rest": {  # [2.1e-15, 0, 0, 1.1e-12, 0]
        "normal": 1e-14, "tangential": 1e-12, "overlap": 1e-12, "velocity": 1e-11, "spin": 1e-12,
    },
    "head_on_sphere_sphere": {  # [0, 0, 0, 1.2e-15, 0]
        "normal": 1e-12, "tangential": 1e-12, "overlap": 1e-12, "velocity": 1e-14, "spin": 1e-12,
    },
    "head_on_sphere_wall": {  # [0, 0, 0, 5.0e-13, 0] (YADE's facets: [1.6e-8, 0, 5.0e-9, 3.0e-9])
        "normal": 1e-12, "tangential": 1e-12, "overlap": 1e-12, "velocity": 3e-12, "spin": 1e-12,
    },
    "large_overlap_spin_sphere_sphere": {  # [9.1e-13, 6.6e-10, 3.3e-11, 9.2e-9, 1.9e-8]
        "normal": 5e-12, "tangential": 3e-9, "overlap": 2e-10, "velocity": 5e-8, "spin": 1e-7,
    },
    "oblique_spin_large_overlap_e02": {  # [8.5e-11, 5.1e-9, core 5.1e-9, 1.0e-10, 2.7e-9, 9.1e-9]
        "normal": 5e-10, "tangential": 3e-8, "tangential_core": 3e-8, "overlap": 5e-10,
        "velocity": 2e-8, "spin": 5e-8,
    },
    "oblique_spin_sphere_sphere": {  # [4.8e-12, 1.7e-9, core 1.7e-9, 1.1e-11, 1.0e-9, 2.4e-9]
        # YADE's own history: [2.7e-5, 7.3e-2, core 3.5e-2, 1.9e-5, 4.1e-3, 9.6e-3]
        "normal": 3e-11, "tangential": 1e-8, "tangential_core": 1e-8, "overlap": 1e-10,
        "velocity": 5e-9, "spin": 1e-8,
    },
    "oblique_spin_sphere_wall": {  # [0, 0, core 0, 0, 0, 0]: the CSV's 10 digits
        # YADE's own facets: [1.7e-8, 0.297, core 1.1e-9, 5.0e-9, 5.0e-3, 1.9e-2], the onset
        # (test_oblique_wall_onset_is_secant_vs_incremental_shear)
        "normal": 1e-12, "tangential": 1e-12, "tangential_core": 1e-12, "overlap": 1e-12,
        "velocity": 1e-12, "spin": 1e-12,
    },
}  # fmt: skip


def _hertz_scale(s: Scenario, frame: pd.DataFrame) -> np.ndarray:
    """The Hertz + damping part of each row's normal force (normal force + cohesion)."""
    ov = frame["overlap"].to_numpy()
    spheres = [b for b in s.bodies if isinstance(b, SphereBody)]
    k = s.cohesion_energy_density
    if len(spheres) == 2:
        coh = laws.cohesion_force(s.law, k, ov, spheres[0].radius, spheres[1].radius)
    elif s.wall_cohesion:
        coh = laws.cohesion_force(s.law, k, ov, spheres[0].radius)
    else:
        coh = np.zeros(len(ov))
    return frame["normal_force"].to_numpy() + np.where(ov > 0, coh, 0.0)


def example_differences(s: Scenario, yade: pd.DataFrame, lig: pd.DataFrame) -> dict[str, float]:
    """max |Δ| of one example: forces over the peak Hertz force (normal force plus
    cohesion: at rest the net force is ~0), the overlap over the max overlap, the
    velocities and spins over their max; ``tangential_core``: rows where both codes'
    Hertz force exceeds :data:`CORE_FRACTION` of its peak."""
    assert len(yade) == len(lig)
    hm_l, hm_y = _hertz_scale(s, lig), _hertz_scale(s, yade)
    scale = float(np.abs(hm_l).max())
    out = {}
    for name, col in (("normal", "normal_force"), ("tangential", "tangential_force")):
        out[name] = float(np.abs(yade[col] - lig[col]).max() / scale)
    core = (hm_l > CORE_FRACTION * scale) & (hm_y > CORE_FRACTION * scale)
    dft = np.abs(yade["tangential_force"] - lig["tangential_force"]).to_numpy()
    out["tangential_core"] = float(dft[core].max() / scale) if core.any() else 0.0
    out["overlap"] = float(np.abs(yade["overlap"] - lig["overlap"]).max() / lig["overlap"].max())
    for name, c in (("velocity", "v"), ("spin", "w")):
        cols = [col for col in lig.columns if col[:2] in (c + "x", c + "y", c + "z")]
        ref = float(np.abs(lig[cols].to_numpy()).max())
        d = float(np.abs(yade[cols].to_numpy() - lig[cols].to_numpy()).max())
        out[name] = d / ref if ref > 0 else d
    return out


def _yade_private(s: Scenario, work: Path, **run_keys: bool) -> pd.DataFrame:
    """YADE with the contact script's private test hooks (``run_keys``), which the
    backend never sets: ``avoid_granular_ratcheting`` (YADE's default sphere–sphere
    kinematics), ``liggghts_shear_history`` (LIGGGHTS's tangential history on YADE's
    own facets); ``secant_shear`` (the callback's version of that history) is the
    scenario's ``yade_secant_shear``, here set explicitly."""
    doc = yade_backend.render(s)
    doc["run"].update(run_keys)
    work.mkdir(parents=True)
    (work / yade_backend.INPUT).write_text(json.dumps(doc))
    log = work / yade_backend.LOG
    outcome = run_yade(
        yade_backend.SCRIPT, [str(work / yade_backend.INPUT), str(work)], work, log=log
    )
    assert outcome.returncode == 0, log.read_text()[-3000:]
    return yade_backend.contact_frame(yade_backend.read_raw(work / yade_backend.RAW), s)


@pytest.fixture(scope="module")
def examples(tmp_path_factory) -> dict:
    """Every shipped example in both codes (as ``cohesion-study contact`` runs it), the
    YADE raw output, and the large-overlap example with YADE's default kinematics."""
    root = tmp_path_factory.mktemp("examples")
    jobs = [(p.stem, sim, p, root / p.stem / sim) for p in EXAMPLES for sim in ("yade", "liggghts")]
    frames = _run_all(root, jobs)
    for p in EXAMPLES:
        raw = root / p.stem / "yade" / "work-yade" / yade_backend.RAW
        frames[p.stem]["yade-raw"] = pd.read_csv(raw) if raw.exists() else None
    frames[LARGE.stem]["yade-ratcheting"] = _yade_private(
        load_scenario(LARGE), root / "ratcheting", avoid_granular_ratcheting=True
    )
    return frames


def test_examples_are_all_covered():
    assert {p.stem for p in EXAMPLES} == set(EXAMPLE_TOLERANCE)


@pytest.mark.yade
@pytest.mark.liggghts
@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_shipped_example_agrees(path, examples, capsys):
    got = examples[path.stem]
    for sim in ("yade", "liggghts"):
        if isinstance(got[sim], BaseException):
            raise got[sim]
    d = example_differences(load_scenario(path), got["yade"], got["liggghts"])
    with capsys.disabled():
        print(f"\n{path.stem}: " + "  ".join(f"{k} {v:.2e}" for k, v in d.items()))
    for name, tol in EXAMPLE_TOLERANCE[path.stem].items():
        assert d[name] <= tol, (name, d)


@pytest.mark.yade
@pytest.mark.liggghts
def test_large_overlap_parity_and_the_ratcheting_negative_control(examples):
    """delta/r = 0.3, sticking, with spin: YADE (LIGGGHTS's kinematics) and LIGGGHTS agree
    to rounding; YADE's default ``avoidGranularRatcheting=True`` would differ by ~14 %.

    Measured (the defaults, LIGGGHTS's shear history in YADE): max |ΔFt| / F_HM 6.6e-10,
    max |Δω| / max |ω| 1.9e-8, max |ΔFn| / F_HM 9e-13 (:data:`EXAMPLE_TOLERANCE`; with
    YADE's own history it was 1.2e-5 of the peak Ft, 2.0e-5 and 9e-10); with ratcheting
    0.14 and 0.14 (its shear increment is scaled by 2r/(2r − δ) = 1.18 and the spins'
    lever is r instead of r − δ/2).
    """
    s = load_scenario(LARGE)
    got = examples[LARGE.stem]
    for sim in ("yade", "liggghts"):
        if isinstance(got[sim], BaseException):
            raise got[sim]
    yade, lig, ratch = got["yade"], got["liggghts"], got["yade-ratcheting"]
    r = s.bodies[0].radius
    soft = s.materials["soft"]
    ystar = laws.effective_young(soft.young, soft.poisson, soft.young, soft.poisson)
    eq = laws.equilibrium_overlap(s.law, s.cohesion_energy_density, ystar, r, r)
    assert lig["overlap"].iloc[0] == pytest.approx(eq, rel=1e-9)  # starts at equilibrium
    ov = lig["overlap"].to_numpy() / r
    assert 0.295 < ov.min() and ov.max() < 0.305  # and stays there
    assert got["yade-raw"]["sliding"].sum() == 0  # sticks throughout: where kinematics matter
    hertz = float(np.abs(_hertz_scale(s, lig)).max())
    ft_peak = float(lig["tangential_force"].max())
    assert ft_peak > 0.04 * hertz

    def diffs(a: pd.DataFrame) -> tuple[float, float, float]:
        dft = float(np.abs(a["tangential_force"] - lig["tangential_force"]).max()) / ft_peak
        w = ["wz1", "wz2"]
        dw = float(np.abs(a[w].to_numpy() - lig[w].to_numpy()).max())
        dfn = float(np.abs(a["normal_force"] - lig["normal_force"]).max()) / hertz
        return dft, dw / float(np.abs(lig[w].to_numpy()).max()), dfn

    dft, dw, dfn = diffs(yade)
    assert dft < 3e-5 and dw < 5e-5 and dfn < 1e-8, (dft, dw, dfn)  # own history: [1.2e-5, 2e-5]
    dft_r, dw_r, _ = diffs(ratch)
    assert dft_r > 0.1 and dw_r > 0.1, (dft_r, dw_r)  # [0.14, 0.14]


@pytest.mark.yade
@pytest.mark.liggghts
def test_oblique_wall_onset_is_secant_vs_incremental_shear(tmp_path, examples):
    """The 30 % tangential difference at first touch of ``oblique_spin_sphere_wall``.

    Both codes check only the *elastic* shear force against the cap and add
    tangential damping while sticking; at first touch the contact point slides at
    5 m/s, so the sticking force is ~7x the cap (226 N vs 29 N, two steps in). Each
    step YADE's Mindlin adds −k_s(δ_n)·Δu_n to its elastic force (tangent stiffness,
    incremental), LIGGGHTS adds Δu_n to a stored displacement and multiplies the sum
    by k_t(δ_n) (secant). With k ∝ sqrt(δ) and δ growing from 0, the secant force is
    1.5-2x the incremental one; it reaches mu·F_n at step 259 (LIGGGHTS slides), the
    incremental one at step 264 (YADE slides). In steps 259-263 LIGGGHTS carries the
    cap (46-53 N), YADE elastic + damping (350-398 N): |ΔF| up to 345 N, 30.6 % of the
    1127 N peak. Checked here step by step (output every step): the secant rule
    applied to YADE's own elastic increments gives LIGGGHTS's onset step exactly and
    LIGGGHTS − YADE while both stick to 1 %. It is intrinsic to the two shear models,
    not to the harness (with LIGGGHTS's history in YADE the difference is 1e-9:
    :func:`test_the_shear_history_rule_is_the_tangential_difference`). YADE runs here
    with its own facets (the backend's ``yade_facets``); a scenario's wall is by default
    a study's, LIGGGHTS's mesh contact in the callback, and agrees to rounding
    (:data:`EXAMPLE_TOLERANCE`).
    """
    doc = yaml.safe_load(ONSET.read_text())
    doc["output_interval"] = doc["dt"]
    doc["duration"] = 3e-5  # to step 300: first touch at step 250
    doc["yade_secant_shear"] = False  # YADE's own rules (on a wall, only its facets matter)
    path = tmp_path / "onset.yaml"
    path.write_text(yaml.safe_dump(doc))
    # YADE's own facets: the scenario's wall is a study's LIGGGHTS mesh by default
    yade = yade_backend.simulate(load_scenario(path), tmp_path / "yade", yade_facets=True).frame
    lig = pd.read_csv(run_contact(path, "liggghts", tmp_path / "liggghts"))
    raw = pd.read_csv(tmp_path / "yade" / yade_backend.RAW)
    ov = yade["overlap"].to_numpy()
    np.testing.assert_allclose(ov, lig["overlap"], rtol=0, atol=1e-9 * ov.max())  # same path
    f = int(np.flatnonzero(ov > 0)[0])
    assert f == 250
    mu = doc["friction"]
    cap = mu * lig["normal_force"].to_numpy()
    ft_l = lig["tangential_force"].to_numpy()
    ft_y = yade["tangential_force"].to_numpy()
    se = raw["shear_elastic"].to_numpy()  # YADE's elastic shear force (collinear here)
    root = np.sqrt(np.where(ov > 0, ov, np.nan))  # k_s / k_s(1)
    du = np.diff(se, prepend=0.0) / root  # k_s(1)·Δu of each step
    secant = root * np.nancumsum(np.where(np.arange(len(ov)) >= f, du, 0.0))
    slide_l = np.flatnonzero(np.abs(ft_l / np.where(cap > 0, cap, np.inf) - 1) < 1e-9)
    slide_y = np.flatnonzero(raw["sliding"].to_numpy() == 1)
    first_l, first_y = int(slide_l[0]), int(slide_y[0])
    assert (first_l, first_y) == (259, 264)
    assert int(np.flatnonzero(secant[f:] > cap[f:])[0]) + f == first_l
    stick = np.arange(f + 1, first_l)
    np.testing.assert_allclose(ft_l[stick] - ft_y[stick], secant[stick] - se[stick], rtol=1e-2)
    lag = np.arange(first_l, first_y)
    peak = float(examples[ONSET.stem]["liggghts"]["normal_force"].max())  # the full run's
    assert float(np.max(ft_y[lag] - ft_l[lag])) / peak == pytest.approx(0.306, abs=0.002)
    after = np.arange(first_y, len(ov))
    np.testing.assert_allclose(ft_y[after], ft_l[after], rtol=1e-6)  # both slide: same cap


#: Clipped (``clip_normal_force: true``), YADE with LIGGGHTS's tangential history
#: against LIGGGHTS: (max |ΔFt| / peak |Fn|, max |Δω| / max |ω|), measured in brackets;
#: YADE's own Mindlin history gives (0.30, 1.9e-2) and (7.4e-2, 9.6e-3).
SHEAR_HISTORY_CONTROL = {
    "oblique_spin_sphere_wall": (3e-9, 5e-9),  # [1.1e-9, 2.3e-9]
    "oblique_spin_sphere_sphere": (3e-4, 1e-4),  # [2.3e-4, 6.8e-5]
}


@pytest.mark.yade
@pytest.mark.liggghts
@pytest.mark.parametrize("stem", sorted(SHEAR_HISTORY_CONTROL))
def test_the_shear_history_rule_is_the_tangential_difference(stem, tmp_path):
    """Positive control of the onset explanation: YADE with LIGGGHTS's tangential
    history (secant: k_t(δ)·Σ Δu; against the wall the contact script's private test
    hook on YADE's facet interaction, sphere–sphere the callback's secant rule,
    ``yade_secant_shear``, the default of studies and scenarios) agrees with LIGGGHTS
    to rounding against the wall and to 2e-4 sphere–sphere, where YADE's own
    (incremental) history differs by 30 % and 7 %. Clipped, so that the hook's cap,
    tan(phi)·|F_n| of YADE's (clipped) normal force, is LIGGGHTS's."""
    path = ROOT / "configs" / "contact" / f"{stem}.yaml"
    s = dataclasses.replace(load_scenario(path), clip_normal_force=True)
    lig = liggghts_contact.simulate(s, tmp_path / "liggghts").frame
    wall = not stem.endswith("sphere_sphere")
    own = yade_backend.simulate(  # YADE's own history, and against a wall its own facets
        dataclasses.replace(s, yade_secant_shear=False), tmp_path / "yade", yade_facets=wall
    ).frame
    # the hook replaces the shear force of YADE's own interactions: a wall contact's; the
    # sphere pair is the callback's, whose secant rule is the compaction jobs' one
    hook = {"liggghts_shear_history": True} if wall else {"secant_shear": True}
    secant = _yade_private(s, tmp_path / "secant", **hook)
    peak = float(lig["normal_force"].max())
    w = [c for c in lig.columns if c[:2] in ("wx", "wy", "wz")]
    w_max = float(np.abs(lig[w].to_numpy()).max())

    def diff(a: pd.DataFrame) -> tuple[float, float]:
        dft = float(np.abs(a["tangential_force"] - lig["tangential_force"]).max()) / peak
        return dft, float(np.abs(a[w].to_numpy() - lig[w].to_numpy()).max()) / w_max

    ft_tol, w_tol = SHEAR_HISTORY_CONTROL[stem]
    d_ft, d_w = diff(secant)
    assert d_ft <= ft_tol and d_w <= w_tol, (d_ft, d_w)
    d_ft_own, d_w_own = diff(own)
    assert d_ft_own > 0.05 and d_w_own > 5e-3, (d_ft_own, d_w_own)
    assert float(np.abs(secant["normal_force"] - lig["normal_force"]).max()) < 1e-8 * peak



# ------------------------------------------------------------------ parity with the defaults

#: Item 3 of issue 20: with a study's defaults both codes agree within 2 % of the peak, in
#: each force component (max |ΔF| over LIGGGHTS's peak of that component).
PARITY = 0.02
E02 = ROOT / "configs" / "contact" / "oblique_spin_large_overlap_e02.yaml"
#: The laws of the 2018 study.
STUDY_LAWS = ("sjkr", "sjkr2", "linear")


def peak_differences(yade: pd.DataFrame, lig: pd.DataFrame) -> dict[str, float]:
    """max |ΔF_n| / peak |F_n| and max |ΔF_t| / peak |F_t|, LIGGGHTS's peaks; a contact
    without tangential force (head-on, at rest) has its F_t difference over peak |F_n|."""
    fn = float(lig["normal_force"].abs().max())
    ft = float(lig["tangential_force"].abs().max())
    return {
        "normal": float(np.abs(yade["normal_force"] - lig["normal_force"]).max()) / fn,
        "tangential": float(np.abs(yade["tangential_force"] - lig["tangential_force"]).max())
        / (ft if ft > 1e-9 * fn else fn),
    }


@pytest.mark.yade
@pytest.mark.liggghts
@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_shipped_example_agrees_within_2_percent_of_peak(path, examples):
    """Every ``configs/contact`` file, as ``cohesion-study contact`` runs it (defaults)."""
    got = examples[path.stem]
    for sim in ("yade", "liggghts"):
        if isinstance(got[sim], BaseException):
            raise got[sim]
    d = peak_differences(got["yade"], got["liggghts"])
    assert d["normal"] <= PARITY and d["tangential"] <= PARITY, d


@pytest.fixture(scope="module")
def e02(tmp_path_factory) -> dict:
    """The oblique spinning impact at delta/R* ~ 0.2, e = 0.2, every study law: both codes
    with the defaults, and YADE with its own shear history (``yade_secant_shear: false``),
    each as ``cohesion-study contact`` runs it, with its ``meta.json``."""
    root = tmp_path_factory.mktemp("e02")
    base = yaml.safe_load(E02.read_text())
    jobs = []
    for law in STUDY_LAWS:
        for variant, extra in (("defaults", {}), ("own", {"yade_secant_shear": False})):
            folder = root / law / variant
            folder.mkdir(parents=True)
            path = folder / "scenario.yaml"
            path.write_text(yaml.safe_dump({**base, "law": law, **extra}, sort_keys=False))
            sims = ("yade", "liggghts") if variant == "defaults" else ("yade",)
            jobs += [((law, variant), sim, path, folder / sim) for sim in sims]
    frames = _run_all(root, jobs)
    for (law, variant), got in frames.items():
        meta = root / law / variant / "yade" / "meta.json"
        got["meta"] = json.loads(meta.read_text()) if meta.exists() else None
    return frames


@pytest.mark.yade
@pytest.mark.liggghts
@pytest.mark.parametrize("law", STUDY_LAWS)
def test_oblique_spinning_impact_at_e02_agrees_with_the_defaults(law, e02, capsys):
    """delta/R* ~ 0.2, e = 0.2, spin: with the defaults YADE and LIGGGHTS agree within 2 %
    of the peak in both components; measured (sjkr, sjkr2, linear): F_n 0.9-1.6e-10,
    F_t 2.0e-8 of the peak. With YADE's own shear history (``yade_secant_shear: false``,
    what scenarios ran before they took a study's switches) F_t differs by 10.2 % of its
    peak (F_n 1.9-4.1e-4), and the run's report says so and names the term."""
    got = e02[(law, "defaults")]
    for sim in ("yade", "liggghts"):
        if isinstance(got[sim], BaseException):
            raise got[sim]
    yade, lig = got["yade"], got["liggghts"]
    r = load_scenario(E02).bodies[0].radius
    rstar = r / 2
    assert 0.19 < lig["overlap"].max() / rstar < 0.22  # [0.200 sjkr, 0.206 sjkr2, linear]
    assert lig["overlap"].iloc[-1] == 0.0  # they part again
    assert lig["tangential_force"].max() > 0.2 * lig["normal_force"].max()  # [0.27-0.28]
    d = peak_differences(yade, lig)
    assert d["normal"] <= PARITY and d["tangential"] <= PARITY, d
    assert d["normal"] < 1e-8 and d["tangential"] < 1e-6, d  # [1.6e-10, 2.0e-8]
    assert got["meta"]["differences"] == [] and got["meta"]["yade_secant_shear"] is True
    own = e02[(law, "own")]
    if isinstance(own["yade"], BaseException):
        raise own["yade"]
    d_own = peak_differences(own["yade"], lig)
    with capsys.disabled():
        print(f"\n{E02.stem} {law}: defaults Fn {d['normal']:.2e} Ft {d['tangential']:.2e} of "
              f"peak; yade_secant_shear false Fn {d_own['normal']:.2e} Ft "
              f"{d_own['tangential']:.2e}")
    assert d_own["tangential"] > 0.05, d_own  # [0.1015-0.1019]
    (difference,) = own["meta"]["differences"]
    assert difference["term"] == "the shear history rule"
    assert difference["key"] == "yade_secant_shear: false"
