"""The study file: materials, interactions, geometry, process, PSDs, setups.

One YAML file defines a whole study; :func:`load_study` validates it into
frozen dataclasses. All quantities are SI: metres, seconds, kilograms,
pascals, J/m³; percentages are 0–100. ``cohesion-study validate FILE`` runs
exactly this loader.

The sections of the file are :mod:`comparison.config.sections`; here the whole
file, its loader, the checks across sections and the job matrix it defines.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from comparison import laws
from comparison.config.fields import all_of, in_range, non_empty, spec, unique
from comparison.config.located import Located
from comparison.config.schema import FrozenDict, describe, load
from comparison.config.sections import (
    PSD,
    Factory,
    Geometry,
    Interactions,
    Margins,
    Material,
    Process,
    Selection,
    Setup,
    SimulatorName,
)
from comparison.laws import CapName, LawName
from comparison.polygon import segments_for_tolerance


@dataclass(frozen=True)
class Study:
    """A whole study: every job is one setup × PSD × law × simulator × seed."""

    name: str = spec("study name")
    materials: dict[str, Material] = spec("materials by name", check=non_empty)
    mixture: dict[str, float] = spec(
        "particle materials and their mass fractions (sum 1)",
        check=all_of(non_empty, in_range(0.0, 1.0)),
    )
    wall_material: str = spec("material of matrix and punches")
    interactions: Interactions = spec("contact parameters")
    geometry: Geometry = spec("die geometry")
    factory: Factory = spec("particle factory")
    process: Process = spec("process stages")
    psds: dict[str, PSD] = spec("particle size distributions by name", check=non_empty)
    setups: tuple[Setup, ...] = spec("setups (paper Table 2)", check=non_empty)
    laws: tuple[LawName, ...] = spec(
        "cohesion laws: none | sjkr | sjkr2 | sjkr2_paper | linear", check=all_of(non_empty, unique)
    )
    simulators: tuple[SimulatorName, ...] = spec(
        "simulators: yade | liggghts", check=all_of(non_empty, unique)
    )
    seeds: tuple[int, ...] = spec("random seeds for the packing", check=all_of(non_empty, unique))
    description: str = spec("free text", default="")
    friction_caps: dict[str, CapName] = spec(
        "friction cap per law, overriding the defaults (sjkr/sjkr2: hertz_minus_cohesion; "
        "linear: hertz)", default_factory=FrozenDict,
    )
    margins: Margins = spec("equivalence margins", default_factory=Margins)
    include: tuple[Selection, ...] = spec(
        "which jobs of setups x psds x laws x simulators x seeds run: those matching any "
        "rule (absent: every job), e.g. the slow punch speeds in LIGGGHTS only",
        default=())
    #: The file the study was loaded from (not a key; not part of equality).
    source: str = dataclasses.field(default="", init=False, compare=False, repr=False)


def load_study(path: str | Path) -> Study:
    """Load and validate a study file; raises :class:`InputError` (exit 2)."""
    study, doc = load(Study, path)
    object.__setattr__(study, "source", str(path))
    _cross_checks(study, doc)
    return study


def schema_reference() -> str:
    """The study file's key reference (docs/study-file.md and ``validate --schema``)."""
    return describe(Study)


# ---------------------------------------------------------------- cross checks


def _cross_checks(s: Study, doc: Located) -> None:
    for name in s.mixture:
        if name not in s.materials:
            raise doc.error(("mixture", name), f"unknown material {name!r}",
                            fix="define it under `materials`: " + ", ".join(s.materials))
    if not math.isclose(sum(s.mixture.values()), 1.0, abs_tol=1e-9):
        raise doc.error(("mixture",), f"mass fractions must sum to 1 (got "
                        f"{sum(s.mixture.values()):.6g})", fix="adjust the fractions")
    if s.wall_material not in s.materials:
        raise doc.error(("wall_material",), f"unknown material {s.wall_material!r}",
                        fix="define it under `materials`: " + ", ".join(s.materials))
    for law in s.friction_caps:
        if law not in laws.LAW_NAMES:
            raise doc.error(("friction_caps", law), f"unknown law {law!r}; allowed: "
                            + ", ".join(laws.LAW_NAMES))
    _check_geometry(s, doc)
    _check_settling(s, doc)
    _check_strength(s, doc)
    for name, psd in s.psds.items():
        _check_psd(name, psd, doc)
    _check_setups(s, doc)
    _check_include(s, doc)




def matrix(s: Study) -> list[tuple[Setup, str, str, str, int]]:
    """The jobs that run, as (setup, psd, law, simulator, seed): setups × PSDs × laws ×
    simulators × seeds, in that nesting order, those the ``include`` rules select (no
    rules: all)."""
    return [(x, psd, law, sim, seed) for x in s.setups for psd in s.psds
            for law in s.laws for sim in s.simulators for seed in s.seeds
            if included(s, x.id, psd, law, sim, seed)]


def included(s: Study, setup: int, psd: str, law: str, simulator: str, seed: int) -> bool:
    """Whether a job of the study's matrix runs (``include``; no rules: every job)."""
    return not s.include or any(r.matches(setup, psd, law, simulator, seed)
                                for r in s.include)


def _check_include(s: Study, doc: Located) -> None:
    known = {"setups": [x.id for x in s.setups], "psds": list(s.psds), "laws": list(s.laws),
             "simulators": list(s.simulators), "seeds": list(s.seeds)}
    for i, rule in enumerate(s.include):
        for key, allowed in known.items():
            for j, value in enumerate(getattr(rule, key) or ()):
                if value not in allowed:
                    raise doc.error(("include", i, key, j), f"{value!r} is not among the "
                                    f"study's {key}", fix="use one of: "
                                    + ", ".join(str(a) for a in allowed))
    if s.include and not matrix(s):
        raise doc.error(("include",), "no job matches any rule",
                        fix="widen a rule or remove `include` to run every job")


def _check_geometry(s: Study, doc: Located) -> None:
    g, f, p = s.geometry, s.factory, s.process
    if g.punch_diameter > g.die_diameter:
        raise doc.error(("geometry", "punch_diameter"), "must not exceed die_diameter "
                        f"({g.punch_diameter:g} > {g.die_diameter:g})")
    if g.initial_gap > g.die_height:
        raise doc.error(("geometry", "initial_gap"), f"the upper punch starts above the "
                        f"matrix ({g.initial_gap:g} > die_height {g.die_height:g})",
                        fix="raise die_height or lower initial_gap")
    if not p.compaction_gap < g.initial_gap:
        raise doc.error(("process", "compaction_gap"), "punch travel cannot happen: the "
                        f"compaction gap {p.compaction_gap:g} must be below the initial gap "
                        f"{g.initial_gap:g}", fix="the punch moves down to compaction_gap")
    if not p.compaction_gap < p.retraction_gap <= g.die_height:
        raise doc.error(("process", "retraction_gap"), "punch travel cannot happen: need "
                        f"compaction_gap < retraction_gap <= die_height (got "
                        f"{p.compaction_gap:g}, {p.retraction_gap:g}, {g.die_height:g})",
                        fix="the punch moves back up to retraction_gap")
    if f.diameter > g.die_diameter:
        raise doc.error(("factory", "diameter"), "the factory must lie inside the die "
                        f"({f.diameter:g} > die_diameter {g.die_diameter:g})")
    if not f.bottom < f.top <= g.initial_gap:
        raise doc.error(("factory", "top"), "need bottom < top <= geometry.initial_gap "
                        f"(got {f.bottom:g}, {f.top:g}, {g.initial_gap:g})",
                        fix="the factory lies between the punches")
    t1, t2 = p.contact_times
    if not t1 < t2 <= p.rest_time:
        raise doc.error(("process", "contact_times"), f"need t1 < t2 <= rest_time "
                        f"(got {t1:g}, {t2:g}, rest_time {p.rest_time:g})")


def _whole_multiple(x: float, unit: float) -> bool:
    ratio = x / unit
    return round(ratio) >= 1 and abs(ratio - round(ratio)) <= 1e-6 * ratio


def _check_settling(s: Study, doc: Located) -> None:
    p = s.process
    if (p.settling_time is None) == (p.settling is None):
        raise doc.error(("process",), "give exactly one of settling_time (settle for a fixed "
                        "time) and settling (settle until the bed is at rest)",
                        fix="e.g. `settling: {until: rest, max_time: 0.2}`")
    st = p.settling
    if st is None or st.until == "time":  # settles exactly max_time: nothing to check
        return
    path = ("process", "settling")
    if not _whole_multiple(st.check_interval, p.save_interval):
        raise doc.error((*path, "check_interval"), f"must be a whole number of save "
                        f"intervals (got {st.check_interval:g} s, save_interval "
                        f"{p.save_interval:g} s)", fix="settling then ends on a saved row")
    if not _whole_multiple(st.max_time, st.check_interval):
        raise doc.error((*path, "max_time"), f"must be a whole number of check intervals "
                        f"(got {st.max_time:g} s, check_interval {st.check_interval:g} s)")
    if st.min_time > st.max_time:
        raise doc.error((*path, "min_time"), f"must not exceed max_time (got "
                        f"{st.min_time:g} > {st.max_time:g})")
    if st.until == "rest" and not any(g != 0.0 for g in p.gravity):
        raise doc.error((*path, "until"), "the rest criterion is relative to the particles' "
                        "weight, and gravity is zero", fix="use `until: time`")


def _check_strength(s: Study, doc: Located) -> None:
    """The diametral test: its platens' material, its start after the contact counts."""
    st = s.process.strength
    if st is None:
        return
    path = ("process", "strength")
    if st.platen_material is not None and st.platen_material not in s.materials:
        raise doc.error((*path, "platen_material"), f"unknown material "
                        f"{st.platen_material!r}",
                        fix="define it under `materials`: " + ", ".join(s.materials))
    if st.platen_material is not None and st.platen_material in s.mixture:
        raise doc.error((*path, "platen_material"), f"{st.platen_material!r} is a particle "
                        "material of the mixture", fix="give the platens a material of "
                        "their own (or leave the key out: wall_material)")
    if st.min_strain >= st.max_strain:
        raise doc.error((*path, "min_strain"), f"must be below max_strain (got "
                        f"{st.min_strain:g} >= {st.max_strain:g})", fix="e.g. `min_strain: "
                        "0.01, max_strain: 0.2`")
    t2 = s.process.contact_times[1]
    if st.start_time is not None and st.start_time < t2:
        raise doc.error((*path, "start_time"), f"the test starts before the second contact "
                        f"count (start_time {st.start_time:g} s < contact_times[1] {t2:g} s)",
                        fix=f"start_time >= {t2:g} s")
    if st.start_time is not None and not _whole_multiple(st.start_time, s.process.save_interval):
        raise doc.error((*path, "start_time"), f"must be a whole number of save intervals "
                        f"(got {st.start_time:g} s, save_interval {s.process.save_interval:g} s)")
    dmax = max(max(psd.diameters) for psd in s.psds.values())
    if st.clearance > 2.0 * dmax:
        raise doc.error((*path, "clearance"), f"{st.clearance:g} m is more than two particle "
                        f"diameters ({2.0 * dmax:g} m): the platens would travel long before "
                        "they touch the compact", fix="e.g. `clearance: 2.0e-4`")


def _check_psd(name: str, psd: PSD, doc: Located) -> None:
    path = ("psds", name)
    given = [k for k in ("mass_fractions", "mass_distribution") if getattr(psd, k) is not None]
    if len(given) != 1:
        raise doc.error(path, "give exactly one of mass_fractions, mass_distribution "
                        f"(got {', '.join(given) or 'neither'})")
    if psd.mass_fractions is not None:
        if len(psd.mass_fractions) != len(psd.diameters):
            raise doc.error((*path, "mass_fractions"), f"needs one fraction per diameter "
                            f"({len(psd.mass_fractions)} for {len(psd.diameters)})")
        total = sum(psd.mass_fractions)
        if not math.isclose(total, 1.0, abs_tol=1e-6):
            raise doc.error((*path, "mass_fractions"), f"fractions must sum to 1 "
                            f"(got {total:.6g})", fix="rescale them")
    if psd.mass_distribution == "normal" and (psd.mean is None or psd.sd is None):
        raise doc.error(path, "mass_distribution normal needs mean and sd")
    if psd.mass_distribution != "normal" and (psd.mean is not None or psd.sd is not None):
        raise doc.error(path, "mean and sd only apply to mass_distribution: normal")
    if psd.count < len(psd.diameters):
        raise doc.error((*path, "count"), f"must be at least the number of classes "
                        f"({len(psd.diameters)})")


def _check_factory_in_polygon(s: Study, setup: Setup, path: tuple, doc: Located) -> None:
    """The factory must fit inside the die polygon (its apothem) at this tolerance."""
    r_die = s.geometry.die_diameter / 2.0
    if setup.tolerance >= r_die:
        raise doc.error(path, f"tolerance {setup.tolerance:g} m is not below the die radius "
                        f"{r_die:g} m", fix="tolerances are in metres: 0.01 mm is 1.0e-5")
    n = segments_for_tolerance(r_die, setup.tolerance)
    apothem = r_die * math.cos(math.pi / n)
    if s.factory.diameter / 2.0 > apothem * (1.0 + 1e-12):
        raise doc.error(("factory", "diameter"), f"the factory (radius {s.factory.diameter / 2:g}"
                        f" m) pokes through the {n}-sided die polygon of setup {setup.id} "
                        f"(apothem {apothem:.6g} m)", fix=f"use a factory diameter <= "
                        f"{2 * apothem:.6g} m")


def _check_setups(s: Study, doc: Located) -> None:
    seen: dict[int, int] = {}
    dia_max = max(max(p.diameters) for p in s.psds.values())
    if dia_max >= s.geometry.die_diameter:
        raise doc.error(("psds",), "particles must be smaller than the die")
    for i, setup in enumerate(s.setups):
        path = ("setups", i)
        if setup.id in seen:
            raise doc.error((*path, "id"), f"setup id {setup.id} repeats setups[{seen[setup.id]}]")
        seen[setup.id] = i
        _check_factory_in_polygon(s, setup, (*path, "tolerance"), doc)
        for psd_name in s.psds:
            if psd_name not in setup.timestep:
                raise doc.error((*path, "timestep"), f"no timestep for PSD {psd_name!r}",
                                fix="give one per PSD: " + ", ".join(s.psds))
        for psd_name, dt in setup.timestep.items():
            tpath = (*path, "timestep", psd_name)
            if psd_name not in s.psds:
                raise doc.error(tpath, f"unknown PSD {psd_name!r}; allowed: "
                                + ", ".join(s.psds))
            radii = [d / 2.0 for d in s.psds[psd_name].diameters]
            t_r = laws.rayleigh_time_strict(radii, s.mixture, s.materials)
            if dt > t_r:
                raise doc.error(tpath, f"timestep {dt:g} s is above the Rayleigh time "
                                f"{t_r:.4g} s of PSD {psd_name!r}", fix="use a timestep "
                                "of 5-30 % of the Rayleigh time")
            ratio = s.process.save_interval / dt
            if abs(ratio - round(ratio)) > 1e-6 * ratio:
                raise doc.error(tpath, f"timestep must divide save_interval "
                                f"{s.process.save_interval:g} s (ratio {ratio:.6g})",
                                fix="choose dt = save_interval / integer, as the paper did")
