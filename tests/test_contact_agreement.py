"""YADE and LIGGGHTS agree contact by contact, for every law.

For each law in ``laws.LAW_NAMES`` x {sphere-sphere, sphere-wall} x {head-on,
oblique with spin} (20 scenarios) both simulators run the same scenario file
through :func:`comparison.contact.runner.run_contact`; the normal- and
tangential-force histories are compared row by row (the rows are the same
times, t = i·output_interval, in both codes). Eight more cases, the four
cohesive laws x {head-on, oblique} against a wall *with* wall cohesion, set
the scenario's optional ``wall_cohesion: true``.

Scenario: the 2018 study's MP spheres (r = 1.05 mm, E = 2.5e8 Pa, nu 0.25, rho
3500) at ±0.25 m/s (sphere-wall: 0.25 m/s; oblique: plus 0.3 m/s relative
tangential speed and 300 rad/s of spin), e = 0.9, mu = 0.3, and a *small*
cohesion energy density k = 3e5 J/m³ (a tenth of the study's) so that the
cohesion force is a visible 7-16 % of the peak force and the spheres still
rebound; dt = 2e-7 s (~1 % of the Rayleigh time), 800 steps, 400 rows. The
wall is of the same material; cohesion is off on walls by default (both
backends), so the five plain sphere-wall laws differ only by their friction
cap, which without cohesion is the same.

Measured (2 cores, ~30 s for the 56 runs) and why the differences remain; the
numbers are max |ΔF| / peak |F_n| over the 28 cases, ``test_report`` prints
each case:

* Normal force, raw: 2.1-2.2e-2 in every case. YADE's Mindlin law clips the
  Hertz+damping normal force at >= 0; LIGGGHTS does not, so at the end of a
  damped contact LIGGGHTS has a viscous attraction (here ~2 % of the peak
  force, larger for smaller e) that YADE has not. Clipping LIGGGHTS's force the
  same way (max(F + F_coh, 0) − F_coh, ``normal_clip``) leaves <= 1.3e-5 (0 to
  4e-9 without cohesion: the same force to rounding until the clip changes the
  trajectories; with cohesion the overlaps then differ by <= 1e-4 of the max
  overlap and so do the cohesion forces).
* Tangential force, raw: 1.7-5.3e-2 (sphere-wall 5.1-5.3e-2, sphere-sphere
  1.7-3.8e-2), from three places:

  - the first rows of a contact: the stick -> slide transition happens one or
    two steps apart (both codes check only the *elastic* shear force against
    the cap and add tangential damping while sticking, so a sticking contact
    can carry several times mu |F_n| there);
  - the end of a contact, where LIGGGHTS's cap mu |F_n| follows its negative
    (unclipped) normal force while YADE's is mu·0;
  - sticking phases inside the contact (``tangential_core``, rows with F_HM >
    20 % of the peak: 1.6-2.5e-2 for sphere-sphere, 1.5e-9 for sphere-wall,
    which slides throughout): YADE integrates the shear force incrementally
    (F_s += −k_s(δ)·Δu_s, the *tangent* stiffness of each step), LIGGGHTS
    stores the shear displacement and multiplies it by the current stiffness
    (F_t = −k_t(δ)·u_s, a *secant* stiffness); with k_t ∝ sqrt(δ) the two part
    whenever the contact sticks while δ changes (here during unloading, where
    YADE's force stays higher).

  Where both codes slide (``tangential_sliding``, 96-216 rows per oblique
  case) they agree to <= 1.7e-6: the same cap for every law and both cap
  semantics (``hertz_minus_cohesion`` in YADE is the callback's cap).
* Overlap: <= 9.7e-5 of the max overlap.
"""

from __future__ import annotations

import itertools
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import pandas as pd
import pytest
import yaml

from comparison import laws
from comparison.contact.runner import run_contact
from comparison.contact.scenario import load_scenario

pytestmark = [pytest.mark.yade, pytest.mark.liggghts]

R = 1.05e-3
K = 3e5
MU = 0.3
E_REST = 0.9
MP = {"young": 2.5e8, "poisson": 0.25, "density": 3500.0}
GEOMETRIES = ("sphere-sphere", "sphere-wall")
MOTIONS = ("head-on", "oblique")
CASES = list(itertools.product(laws.LAW_NAMES, GEOMETRIES, MOTIONS))
#: Sphere-wall with wall cohesion on (the scenario's ``wall_cohesion: true``).
WALL_COHESION = "sphere-wall+cohesion"
WALL_COHESION_CASES = list(
    itertools.product(("sjkr", "sjkr2", "sjkr2_paper", "linear"), (WALL_COHESION,), MOTIONS)
)
ALL_CASES = CASES + WALL_COHESION_CASES
CASE_IDS = ["-".join(c) for c in ALL_CASES]

#: Asserted max |ΔF| / peak |F_n| per quantity: the measured worst case over the
#: 28 cases (in brackets), rounded up. ``test_report`` prints every case.
TOLERANCE = {
    "normal": 2.5e-2,  # [2.18e-2] LIGGGHTS's unclipped viscous attraction at the end
    "normal_clip": 1e-4,  # [1.3e-5] after clipping LIGGGHTS the way YADE clips
    "overlap": 5e-4,  # [9.7e-5] of the max overlap; trajectories part after the clip
    "tangential": 6e-2,  # [5.3e-2] stick/slide onset transient, clip tail, stick phases
    "tangential_core": 3e-2,  # [2.5e-2] F_HM > 20 % of peak: secant vs incremental shear
    "tangential_sliding": 1e-5,  # [1.7e-6] both codes sliding: at the same cap
}
#: Rows where the Hertz–Mindlin force exceeds this fraction of the peak (and that are
#: past the first ``ONSET_ROWS`` contact rows) are the contact's "core".
CORE_FRACTION = 0.2
ONSET_ROWS = 3


def scenario_doc(law: str, geometry: str, motion: str) -> dict:
    """The scenario file content of one case (keys exactly as the schema)."""
    extra = {"wall_cohesion": True} if geometry == WALL_COHESION else {}
    gap = 2e-6
    oblique = motion == "oblique"
    if geometry == "sphere-sphere":  # sphere-wall and sphere-wall+cohesion: the wall case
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
        "law": law,
        "friction_cap": None,
        "dt": 2e-7,
        "duration": 1.6e-4,
        "output_interval": 4e-7,
        "restitution": E_REST,
        "friction": MU,
        "cohesion_energy_density": K,
        "gravity": [0.0, 0.0, 0.0],
        "materials": {"mp": MP},
        "bodies": bodies,
        **extra,
    }


@dataclass(frozen=True)
class Comparison:
    """max |Δ| / peak |F_n| of one case (overlap: / max overlap); see :func:`compare`."""

    peak: float
    normal: float
    normal_clip: float
    tangential: float
    tangential_core: float
    tangential_sliding: float
    sliding_rows: int
    overlap: float


def _hertz_part(law: str, geometry: str, frame: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """(F_HM, F_coh): the Hertz+damping normal force and the cohesion force of each row."""
    ov = frame["overlap"].to_numpy()
    if geometry == "sphere-sphere":
        f_coh = np.where(ov > 0, laws.cohesion_force(law, K, ov, R, R), 0.0)
    elif geometry == WALL_COHESION:
        f_coh = np.where(ov > 0, laws.cohesion_force(law, K, ov, R), 0.0)
    else:
        f_coh = np.zeros(len(ov))  # no cohesion on walls
    return frame["normal_force"].to_numpy() + f_coh, f_coh


def compare(law: str, geometry: str, yade: pd.DataFrame, lig: pd.DataFrame) -> Comparison:
    """Row-by-row differences of the two histories (same times).

    ``normal_clip`` compares YADE with LIGGGHTS's normal force clipped as YADE
    clips it (Hertz+damping part >= 0). ``tangential_core`` looks only at rows
    where both codes' Hertz–Mindlin force exceeds :data:`CORE_FRACTION` of the
    peak, past the first :data:`ONSET_ROWS` contact rows; ``tangential_sliding``
    at the core rows where both codes slide (tangential force at their cap).
    """
    assert len(yade) == len(lig), "both codes must write the same rows"
    np.testing.assert_allclose(yade["time"], lig["time"], rtol=1e-12, atol=1e-18)
    peak = float(lig["normal_force"].abs().max())
    touching = lig["overlap"].to_numpy() > 0
    hm_l, coh_l = _hertz_part(law, geometry, lig)
    hm_y, coh_y = _hertz_part(law, geometry, yade)
    fn_l = lig["normal_force"].to_numpy()
    fn_clip = np.where(touching, np.maximum(hm_l, 0.0) - coh_l, 0.0)
    fn_y = yade["normal_force"].to_numpy()
    ft_l = lig["tangential_force"].to_numpy()
    ft_y = yade["tangential_force"].to_numpy()
    dft = np.abs(ft_y - ft_l) / peak
    rows = np.flatnonzero(touching)
    core = np.zeros(len(lig), dtype=bool)
    if rows.size > ONSET_ROWS:
        core[rows[ONSET_ROWS] :] = True
    core &= (hm_l > CORE_FRACTION * peak) & (hm_y > CORE_FRACTION * peak)
    cap = laws.resolve_cap(law, None)
    with np.errstate(divide="ignore", invalid="ignore"):
        # at the cap (not above it: a sticking contact's damping can exceed the cap)
        slide_l = np.abs(ft_l / laws.coulomb_cap(MU, hm_l, coh_l, cap) - 1.0) < 1e-6
        slide_y = np.abs(ft_y / laws.coulomb_cap(MU, hm_y, coh_y, cap) - 1.0) < 1e-6
    sliding = core & slide_l & slide_y
    d_ov = np.max(np.abs(yade["overlap"].to_numpy() - lig["overlap"].to_numpy()))
    return Comparison(
        peak=peak,
        normal=float(np.max(np.abs(fn_y - fn_l)) / peak),
        normal_clip=float(np.max(np.abs(fn_y - fn_clip)) / peak),
        tangential=float(dft.max()),
        tangential_core=float(dft[core].max()) if core.any() else 0.0,
        tangential_sliding=float(dft[sliding].max()) if sliding.any() else 0.0,
        sliding_rows=int(sliding.sum()),
        overlap=float(d_ov / lig["overlap"].max()),
    )


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> dict[tuple[str, str, str], object]:
    """Run all 56 simulations, two at a time (one per core); value: frames or the error."""
    root = tmp_path_factory.mktemp("agreement")
    jobs = []
    for case in ALL_CASES:
        folder = root / "-".join(case)
        folder.mkdir()
        path = folder / "scenario.yaml"
        path.write_text(yaml.safe_dump(scenario_doc(*case), sort_keys=False))
        for sim in ("yade", "liggghts"):
            jobs.append((case, sim, path, folder / sim))

    def run(job):
        case, sim, path, out = job
        try:
            return case, sim, pd.read_csv(run_contact(path, sim, out))
        except Exception as err:  # reported by the test of that case
            return case, sim, err

    frames: dict = {}
    with ThreadPoolExecutor(max_workers=2) as pool:
        for case, sim, value in pool.map(run, jobs):
            frames.setdefault(case, {})[sim] = value
    return frames


def _frames(results, case) -> tuple[pd.DataFrame, pd.DataFrame]:
    got = results[case]
    for sim in ("yade", "liggghts"):
        if isinstance(got[sim], BaseException):
            raise got[sim]
    return got["yade"], got["liggghts"]


@pytest.mark.parametrize("case", ALL_CASES, ids=CASE_IDS)
def test_force_histories_agree(case, results):
    law, geometry, motion = case
    yade, lig = _frames(results, case)
    c = compare(law, geometry, yade, lig)
    for name, tol in TOLERANCE.items():
        assert getattr(c, name) <= tol, (name, c)
    if motion == "head-on":
        assert lig["tangential_force"].max() < 1e-9 * c.peak
        assert yade["tangential_force"].max() < 1e-6 * c.peak
    else:  # the comparison at the cap is not empty
        assert c.sliding_rows > (150 if geometry == "sphere-wall" else 50)
    if geometry == WALL_COHESION:  # the wall's cohesion is a visible part of the force
        assert laws.cohesion_force(law, K, lig["overlap"].max(), R) > 0.03 * c.peak


def test_cohesion_is_a_visible_fraction(results):
    """The scenario is chosen so that cohesion matters: 5-20 % of the peak force."""
    for law in ("sjkr", "sjkr2", "sjkr2_paper", "linear"):
        _, lig = _frames(results, (law, "sphere-sphere", "head-on"))
        ov = lig["overlap"].max()
        frac = laws.cohesion_force(law, K, ov, R, R) / lig["normal_force"].max()
        assert 0.05 < frac < 0.25, (law, frac)


def test_report(results, capsys):
    """Print the agreement table (always shown, also without ``-s``)."""
    rows = []
    for case in ALL_CASES:
        try:
            yade, lig = _frames(results, case)
        except Exception as err:
            rows.append(f"{'-'.join(case):42s} failed: {err}")
            continue
        c = compare(case[0], case[1], yade, lig)
        rows.append(
            f"{'-'.join(case):42s} {c.peak:6.4f} N  Fn {c.normal:.1e}  Fn(clip) "
            f"{c.normal_clip:.1e}  Ft {c.tangential:.1e}  Ft(core) {c.tangential_core:.1e}  "
            f"Ft(sliding, {c.sliding_rows:3d} rows) {c.tangential_sliding:.1e}  "
            f"overlap {c.overlap:.1e}"
        )
    with capsys.disabled():
        print("\nYADE vs LIGGGHTS: max |dF| / peak |Fn|\n" + "\n".join(rows))
    assert not [r for r in rows if " failed: " in r]


def test_scenario_docs_are_valid(tmp_path):
    assert len(CASES) == 20
    for case in CASES:
        path = tmp_path / ("-".join(case) + ".yaml")
        path.write_text(yaml.safe_dump(scenario_doc(*case), sort_keys=False))
        s = load_scenario(path)
        assert s.law == case[0] and round(s.duration / s.dt) == 800
