"""The contact model of a YADE run: Hertz–Mindlin plus one area-based cohesion law.

:class:`ContactModel` holds the parameters and decides what the cohesion callback
must do (which cap it applies, whether it unclips the normal force); the design is
in ``docs/yade-cohesion.md``. No YADE import: it is unit-tested without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from comparison import laws
from comparison.yade import walls as walls_mod

#: tan(phi) of a material whose contacts the callback caps: YADE never slides them.
UNCAPPED_TAN = 1.0e15
UNCAPPED_FRICTION_ANGLE = math.atan(UNCAPPED_TAN)
#: Default Verlet skin of the cohesion pair list, in units of the smallest radius.
DEFAULT_SKIN_RADII = 0.25


@dataclass(frozen=True)
class ContactModel:
    """Contact parameters of a YADE run with one cohesion law.

    Parameters
    ----------
    law:
        One of :data:`comparison.laws.LAW_NAMES`.
    cohesion_energy_density:
        k of F = k A for particle–particle contacts [J/m³].
    friction:
        mu = tan(phi) of particle–particle contacts.
    restitution:
        Coefficient of restitution e (one value for every pair; LIGGGHTS-style
        damping through ``laws.yade_beta``).
    friction_cap:
        ``hertz`` | ``hertz_minus_cohesion``; None means ``laws.DEFAULT_CAP[law]``.
    wall_cohesion:
        Also apply the law to particle–wall (facet) contacts. Off by default.
    wall_friction:
        mu of particle–wall contacts; None means ``friction``.
    wall_cohesion_energy_density:
        k of particle–wall contacts; None means ``cohesion_energy_density``.
    unclip_normal:
        Add back the attractive part of the Hertz + damping normal force that
        YADE clips, as LIGGGHTS 3.8 (``docs/yade-cohesion.md``). Off by default.
    secant_shear:
        Give sphere–sphere contacts LIGGGHTS's shear history: each step the
        callback's compiled pass rescales every contact's elastic shear force by
        k_s(δ_now)/k_s(δ_prev) = sqrt(δ_now/δ_prev), so that it is the stored
        displacement times the current stiffness (LIGGGHTS) rather than YADE's
        sum of increments at the stiffness of each step, and caps it on the normal
        force applied (unclipped unless clipping is on). Off by default.
    ratcheting:
        The sphere–sphere shear increment with YADE's default kinematics
        (``Ig2_Sphere_Sphere_ScGeom(avoidGranularRatcheting=True)``: translation scaled by
        (r1 + r2)/(r1 + r2 − δ), the spins' levers the full radii). Off by default:
        LIGGGHTS's kinematics (levers r − δ/2), as the engines' Ig2 is set.
    callback_cap:
        Run the callback even for plain Hertz–Mindlin (``docs/yade-cohesion.md``).
        None (default): only when the model needs it. True with
        ``hertz_minus_cohesion`` and no cohesion reproduces YADE's own contacts and
        cap through the callback's compiled pass: a check of the callback path.
    """

    law: str
    cohesion_energy_density: float
    friction: float
    restitution: float
    friction_cap: str | None = None
    wall_cohesion: bool = False
    wall_friction: float | None = None
    wall_cohesion_energy_density: float | None = None
    unclip_normal: bool = False
    callback_cap: bool | None = None
    secant_shear: bool = False
    ratcheting: bool = False

    def __post_init__(self) -> None:
        laws.check_law(self.law)
        laws.resolve_cap(self.law, self.friction_cap)
        laws.damping_beta(self.restitution)
        for name in (
            "cohesion_energy_density",
            "friction",
            "wall_friction",
            "wall_cohesion_energy_density",
        ):
            value = getattr(self, name)
            if value is not None and not (value >= 0.0 and math.isfinite(value)):
                raise ValueError(f"{name} must be finite and >= 0 (got {value!r})")
        if self.callback_cap and self.cap != "hertz_minus_cohesion":
            raise ValueError(
                "callback_cap=True needs friction_cap 'hertz_minus_cohesion' "
                "(the 'hertz' cap is YADE's own)"
            )

    @property
    def cap(self) -> str:
        """The resolved friction cap."""
        return laws.resolve_cap(self.law, self.friction_cap)

    @property
    def k(self) -> float:
        """Particle–particle cohesion energy density (0 for law ``none``)."""
        return 0.0 if self.law == "none" else float(self.cohesion_energy_density)

    @property
    def k_wall(self) -> float:
        """Particle–wall cohesion energy density (0 unless ``wall_cohesion``)."""
        if not self.wall_cohesion or self.law == "none":
            return 0.0
        k = self.wall_cohesion_energy_density
        return float(self.cohesion_energy_density if k is None else k)

    @property
    def mu_wall(self) -> float:
        """Particle–wall friction coefficient."""
        return float(self.friction if self.wall_friction is None else self.wall_friction)

    @property
    def beta(self) -> float:
        """YADE's ``betan`` = ``betas``."""
        return laws.yade_beta(self.restitution)

    @property
    def caps_in_callback(self) -> bool:
        """Whether the callback applies the friction cap of particle–particle contacts."""
        if self.callback_cap is not None:
            return bool(self.callback_cap)
        return self.cap == "hertz_minus_cohesion" and self.k > 0.0

    @property
    def caps_walls_in_callback(self) -> bool:
        """Whether the callback also caps particle–wall contacts (only with wall cohesion)."""
        return self.caps_in_callback and self.wall_cohesion

    @property
    def needs_callback(self) -> bool:
        """False for plain Hertz–Mindlin (no cohesion, YADE's own cap, clipping kept)."""
        return (
            self.k > 0.0
            or self.k_wall > 0.0
            or self.caps_in_callback
            or self.unclip_normal
            or self.secant_shear
        )

    def wall_material(self, young: float, poisson: float) -> walls_mod.WallMaterial:
        """The particle–wall contact parameters of a LIGGGHTS mesh wall (a ``MeshWall``)."""
        return walls_mod.WallMaterial(
            young=young,
            poisson=poisson,
            friction=self.mu_wall,
            restitution=self.restitution,
            cohesion_energy_density=self.k_wall,
            law=self.law,
            cap=self.cap,
            clip=not self.unclip_normal,
        )

    def friction_angle(self, *, wall: bool) -> float:
        """``frictionAngle`` for a particle (``wall=False``) or wall material.

        With a callback the sphere–sphere contacts are the callback's alone (YADE never
        pairs two spheres), so the particles' angle only meets the walls', and YADE takes
        the smaller: the particles get :data:`UNCAPPED_FRICTION_ANGLE`, the walls
        ``atan(mu_wall)``, or the same uncapped angle where the callback caps them.
        """
        if wall:
            if self.caps_walls_in_callback:
                return UNCAPPED_FRICTION_ANGLE
            return math.atan(self.mu_wall)
        return UNCAPPED_FRICTION_ANGLE if self.needs_callback else math.atan(self.friction)

    def describe(self) -> dict[str, Any]:
        """JSON-able summary for meta files."""
        return {
            "law": self.law,
            "friction_cap": self.cap,
            "cohesion_energy_density": self.k,
            "wall_cohesion": self.wall_cohesion,
            "wall_cohesion_energy_density": self.k_wall,
            "friction": self.friction,
            "wall_friction": self.mu_wall,
            "restitution": self.restitution,
            "betan": self.beta,
            "betas": self.beta,
            "unclip_normal": self.unclip_normal,
            "secant_shear": self.secant_shear,
            "ratcheting": self.ratcheting,
            "cap_in_callback": self.caps_in_callback,
            "wall_cap_in_callback": self.caps_walls_in_callback,
        }
