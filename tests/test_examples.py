"""The examples under examples/: each runs in its tiny version and its result is checked;
the agglomerate drop also in LIGGGHTS from the same particles. And the scenes' measures on
hand-built particle sets with known answers."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from comparison.measure import network
from comparison.measure.results.spheres import fragment_sizes
from comparison.scenes import agglomerate as agg
from comparison.scenes.heap import Drum, Heap, repose_angle, surface_angle
from comparison.simulators import PACKAGE_PARENT, run_yade

EXAMPLES = PACKAGE_PARENT / "examples"


def _example(tmp_path: Path, name: str, *args: str) -> dict:
    tmp_path.mkdir(parents=True, exist_ok=True)
    out = tmp_path / f"{name}.json"
    log = tmp_path / f"{name}.log"
    outcome = run_yade(EXAMPLES / f"{name}.py", ["--tiny", *args, "--out", str(out)], tmp_path,
                       log=log, timeout=900)  # fmt: skip
    text = log.read_text(errors="replace")
    assert outcome.returncode == 0, text[-3000:]
    return {**json.loads(out.read_text()), "log": text}


# ------------------------------------------------------------------ measures


def test_fragment_sizes_of_known_sets() -> None:
    r = np.full(6, 1.0)
    pos = np.array([[0, 0, 0], [1.9, 0, 0], [3.8, 0, 0], [10, 0, 0], [11.9, 0, 0], [20, 0, 0]])
    assert fragment_sizes(pos, r) == [3, 2, 1]
    assert fragment_sizes(pos * 1.1, r) == [1] * 6  # 2.09 apart: no contact
    assert network.fragment_sizes(4, np.array([0, 2]), np.array([1, 3])) == [2, 2]


@pytest.mark.parametrize("angle", [20.0, 35.0])
def test_repose_angle_of_a_cone(angle: float) -> None:
    r, base = 1.0e-3, 0.02
    slope = math.tan(math.radians(angle))
    pts = []
    for rho in np.arange(0.0, base, r):
        for phi in np.linspace(0, 2 * math.pi, max(int(2 * math.pi * rho / r), 1), endpoint=False):
            top = (base - rho) * slope
            for z in np.arange(r, top - r + 1e-12, 2 * r):
                pts.append((rho * math.cos(phi), rho * math.sin(phi), z))
            pts.append((rho * math.cos(phi), rho * math.sin(phi), top - r))
    pts_a = np.array(pts)
    got = repose_angle(pts_a, np.full(len(pts_a), r), plate_radius=0.03)
    assert got == pytest.approx(angle, abs=1.5)


def test_surface_angle_of_an_inclined_bed() -> None:
    r = 1.0e-3
    xs = np.arange(-0.015, 0.015, r)
    pts = np.array([(x, 0.0, z) for x in xs for z in np.arange(-0.018, 0.5 * x - r, 2 * r)])
    got = surface_angle(pts, np.full(len(pts), r), drum_radius=0.02)
    assert got == pytest.approx(math.degrees(math.atan(0.5)), abs=1.5)


def test_the_agglomerate_is_a_ball_at_the_laws_equilibrium_overlap() -> None:
    s = agg.Agglomerate()
    p = s.particles()
    assert 200 <= len(p) <= 300
    assert (p[:, 2] - p[:, 3]).min() == pytest.approx(s.gap)
    d = np.linalg.norm(p[1:, :3] - p[0, :3], axis=1)
    assert d.min() < 2 * s.radius  # neighbours overlap
    assert fragment_sizes(p[:, :3], p[:, 3]) == [len(p)]  # one connected ball
    assert agg.Agglomerate(law="none").overlap() == 0.0


# ------------------------------------------------------------------ the examples in YADE


@pytest.mark.yade
@pytest.mark.liggghts
def test_agglomerate_drop_in_both_codes(tmp_path: Path) -> None:
    """The example, and its LIGGGHTS twin from the same particles and law through the
    harness: SJKR breaks the tiny ball, SJKR2 (four times its area) holds it, in both."""
    base = agg.Agglomerate().tiny()
    for law in ("sjkr", "sjkr2"):
        setup = dataclasses.replace(base, law=law)
        y = agg.run_yade(setup, tmp_path / law / "yade")
        lg = agg.run_liggghts(setup, tmp_path / law / "liggghts")
        n = len(setup.particles())
        assert y["spheres"] == lg["spheres"] == n
        if law == "sjkr2":
            assert y["fragments"] == lg["fragments"] == 1
        else:
            assert y["fragments"] >= 8 and lg["fragments"] >= 8
            assert y["largest_fraction"] <= 0.6 and lg["largest_fraction"] <= 0.6
        # the example's own account: the engine's contact network, as printed
        end = json.loads((tmp_path / law / "yade" / "end.json").read_text())
        assert sum(end["fragment_sizes"]) == n
        assert "fragments:" in (tmp_path / law / "yade" / "yade.log").read_text()


@pytest.mark.yade
def test_heap_poured_with_spheres_inserted_and_erased(tmp_path: Path) -> None:
    out = _example(tmp_path, "heap_funnel")
    tiny = Heap().tiny()
    assert out["inserted"] == tiny.batches * tiny.batch
    assert out["erased"] >= 1  # some rolled off the plate and were erased mid-run
    assert out["stats"]["refreshes"] >= tiny.batches
    assert out["on_plate"] >= 10
    # a tiny heap (a few dozen spheres) is a smoke test of the angle, not a measurement of it
    # (that is test_repose_angle_of_a_cone's): a finite angle a heap can have
    assert 0.0 <= out["angle"] <= 60.0


@pytest.mark.yade
def test_rotating_drum_has_a_sloped_surface(tmp_path: Path) -> None:
    out = _example(tmp_path, "rotating_drum")
    assert len(out["spheres"]) == len(Drum().tiny().particles())
    assert 5.0 <= out["angle"] <= 50.0
    assert out["stats"]["contacts_last"] > len(out["spheres"])  # a bed, not a gas
