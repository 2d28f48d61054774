"""Where a scenario's YADE run differs from LIGGGHTS's by choice: the report's terms.

With a study's defaults (the interaction switches of
:class:`comparison.config.sections.Switches`) YADE's callback computes every term of a
contact as LIGGGHTS 3.8.0 does, and :func:`differences` is empty. A switch set to
YADE's own Mindlin rule makes one term differ; the run's ``meta.json`` lists it under
``differences`` and ``cohesion-study contact`` prints it, so that a difference between
the two codes' histories is never left unexplained. Pure: no simulator.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from comparison.contact.scenario import Scenario, SphereBody


@dataclass(frozen=True)
class Difference:
    """One term of the contact model that YADE computes otherwise than LIGGGHTS."""

    term: str  #: the term's name
    key: str  #: the scenario key and value that select it
    yade: str  #: what YADE computes
    liggghts: str  #: what LIGGGHTS computes
    effect: str  #: where it shows in the histories

    def line(self) -> str:
        """One sentence for the console."""
        return (f"YADE differs from LIGGGHTS in {self.term} ({self.key}): YADE {self.yade}; "
                f"LIGGGHTS {self.liggghts}. {self.effect}")

    def as_dict(self) -> dict[str, Any]:
        """JSON-able, for ``meta.json``."""
        return asdict(self)


#: The term ``yade_secant_shear: false`` changes.
SHEAR_HISTORY = "the shear history rule"


#: The term YADE's own facets change (the backend's ``yade_facets`` check).
WALL_CONTACT = "the wall contact"


def differences(s: Scenario, *, yade_facets: bool = False) -> list[Difference]:
    """The terms in which YADE's run of ``s`` differs from LIGGGHTS's (empty: none).

    ``yade_facets``: the YADE run's wall is YADE's own two facets (the backend's check of
    YADE's physics, never a scenario key), not a study's LIGGGHTS mesh wall."""
    out = []
    sphere_pair = isinstance(s.bodies[1], SphereBody)
    if yade_facets and not sphere_pair:
        out.append(Difference(
            term=WALL_CONTACT,
            key="yade_facets (the YADE backend's check, not a scenario key)",
            yade="meets the sphere with its own facets and Mindlin contact (incremental shear "
                 "history, its cap on its clipped normal force)",
            liggghts="with its mesh wall (secant shear history, its own cap)",
            effect="The tangential force differs from first touch, where the contact sticks "
                   "longer in YADE.",
        ))
    if not s.yade_secant_shear and sphere_pair:
        cap = ("" if s.clip_normal_force else
               " Its Coulomb cap is also YADE's, tan(phi) x YADE's clipped normal force: 0 "
               "where the Hertz + damping force attracts at the end of a contact, where "
               "LIGGGHTS's is mu |F_HM|.")
        out.append(Difference(
            term=SHEAR_HISTORY,
            key="yade_secant_shear: false",
            yade="sums the elastic shear force increment by increment, each at the stiffness "
                 "of its step, k_s(delta_n) du_n (incremental, YADE's Mindlin)",
            liggghts="stores the shear displacement and multiplies it by the current "
                     "stiffness, k_t(delta) sum(du) (secant)",
            effect="The tangential force differs wherever the overlap changes while the "
                   "contact sticks (with k ~ sqrt(delta) the secant force is larger while "
                   "delta grows), and the contact starts sliding later in YADE; the spins "
                   "and, through them, the trajectories follow." + cap,
        ))
    return out


def not_applicable(s: Scenario) -> list[str]:
    """Switches set to YADE's own rule that do not act on this scenario (said, not hidden)."""
    if not s.yade_secant_shear and not isinstance(s.bodies[1], SphereBody):
        return ["yade_secant_shear: false acts on sphere-sphere contacts only; a wall is "
                "a LIGGGHTS mesh in both codes, as in a study: no difference"]
    return []
