"""A job's process as data: stages over meshes, with motions, removals and a stop
(standard library only: YADE imports it).

Every stage of ``setup.json``'s ``derived.schedule`` is a :class:`ProcessStage`: which
meshes move during it (a velocity per mesh; a mesh not named is at rest), which meshes
are taken out of the scene as it starts, and how it ends (``stop``). Both backends run
the list :func:`process_stages` gives, at the steps of the job's step plan
(:mod:`comparison.inputs.stepplan`):

* LIGGGHTS (:mod:`comparison.liggghts.render`): at each stage's first step, ``unfix``
  the motions of the stage before, take the removed meshes out (their contact fix and
  the mesh), ``fix move/mesh ... linear`` each motion, then the stage's own commands and
  its stop (a ``run`` to the next event; a loop for ``rest`` and ``force_drop``);
* YADE (:mod:`comparison.yade.stages`): one ``TranslationEngine`` per moving mesh
  (its axis the direction of its motions), its velocity set at each stage's first step;
  removed meshes erased (facets and the callback's mesh wall).

Stops: ``time`` (the stage lasts its planned steps), ``rest`` (settling until the bed's
kinetic energy is below a threshold, :class:`~comparison.inputs.schedule.SettlingPlan`),
``force_drop`` (the diametral test: the platen force fell to a fraction of its peak, or
the latest end, :class:`~comparison.inputs.strength.StrengthPlan`). A new process adds
its stages here, its meshes to the job's files and, if it needs one, a stop to both
backends: ``docs/how-to/adding-a-process.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from comparison.inputs.strength import PLATENS, STAGE, StrengthPlan

#: How a stage may end.
STOPS = ("time", "rest", "force_drop")
#: The mesh the punch schedule moves, and the die the rest removes.
UPPER_PUNCH, MATRIX = "upper_punch", "matrix"

Vector = tuple[float, float, float]


@dataclass(frozen=True)
class ProcessStage:
    """One stage: its name, the meshes' velocities during it [m/s], the meshes removed at
    its start, its stop and a one-line description (the deck's block title)."""

    name: str
    motions: dict[str, Vector] = field(default_factory=dict)
    removes: tuple[str, ...] = ()
    stop: str = "time"
    title: str = ""

    def __post_init__(self) -> None:
        if self.stop not in STOPS:
            raise ValueError(f"stage {self.name!r}: unknown stop {self.stop!r}; allowed: "
                             + ", ".join(STOPS))


def _num(value: float) -> str:
    """A number as the deck writes it (``repr``)."""
    return repr(float(value))


def process_stages(setup: dict[str, Any]) -> list[ProcessStage]:
    """The stages of a job (``setup.json``: ``derived.schedule``, ``derived.settling``,
    ``derived.strength``), in order."""
    derived = setup["derived"]
    settling = derived.get("settling") or {}
    test = derived.get("strength")
    out = []
    for s in derived["schedule"]:
        name, v = s["name"], float(s["punch_velocity"])
        if name == "settling":
            out.append(ProcessStage(
                name, stop="rest" if settling.get("until") == "rest" else "time",
                title="settling, upper punch at rest"))
        elif name == "compaction":
            out.append(ProcessStage(name, {UPPER_PUNCH: (0.0, 0.0, v)},
                                    title=f"compaction, upper punch down at {_num(-v)} m/s"))
        elif name == "retraction":
            out.append(ProcessStage(name, {UPPER_PUNCH: (0.0, 0.0, v)},
                                    title=f"retraction, upper punch up at {_num(v)} m/s"))
        elif name == "rest":
            out.append(ProcessStage(
                name, removes=(MATRIX,),
                title="rest: matrix removed, upper punch at rest"
                + (", platens waiting" if test is not None else "")))
        elif name == STAGE and test is not None:
            plan = StrengthPlan.from_dict(test)
            u = plan.platen_speed
            out.append(ProcessStage(
                name, {PLATENS[0]: (u, 0.0, 0.0), PLATENS[1]: (-u, 0.0, 0.0)},
                stop="force_drop",
                title=f"diametral test: platens close at {_num(u)} m/s each until the force "
                f"falls to {_num(plan.force_fraction)} of its peak or the gap to "
                f"{_num(1.0 - plan.max_strain)} x the die diameter"))
        else:
            raise ValueError(f"no process stage {name!r} (derived.schedule)")
    return out


def moving_meshes(stages: list[ProcessStage]) -> dict[str, Vector]:
    """Every mesh some stage moves, with the unit direction of its motions (a YADE
    ``TranslationEngine``'s axis: the first non-zero velocity's). A mesh whose motions are
    not along one line raises ValueError."""
    axes: dict[str, Vector] = {}
    for stage in stages:
        for mesh, v in stage.motions.items():
            norm = sum(c * c for c in v) ** 0.5
            if norm == 0.0:
                axes.setdefault(mesh, (0.0, 0.0, 0.0))
                continue
            unit = (v[0] / norm, v[1] / norm, v[2] / norm)
            axis = axes.get(mesh)
            if axis is None or axis == (0.0, 0.0, 0.0):
                axes[mesh] = unit
            elif abs(abs(sum(a * b for a, b in zip(axis, unit, strict=True))) - 1.0) > 1e-12:
                raise ValueError(f"mesh {mesh!r} moves along more than one line")
    return axes


def speed_along(v: Vector, axis: Vector) -> float:
    """The signed speed of velocity ``v`` along the unit ``axis``."""
    return float(sum(a * b for a, b in zip(v, axis, strict=True)))
