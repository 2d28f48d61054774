"""The callback's predicted sphere states (``CohesionCallback.predict_states``) inside YADE.

A heap of 40 cohesive spheres pressed onto a rising facet floor and against each other
under gravity (sphere–sphere and sphere–facet contacts, sliding and sticking, the floor's
contacts computed by the callback's facet pass from the facets' states, which it still
reads every call), stepped once reading every state from
YADE and once predicting them (checked every 7 calls): every sphere's position,
velocity and spin agree bit for bit at every step, also with one sphere not dynamic
(moving at its own velocity through the heap). A velocity changed from Python
without ``invalidate()`` is caught at the next check (``StateMismatch``); with it the run
goes on. A scene the prediction cannot follow (a sphere with some of its DOFs
blocked, numerical damping) is refused.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from comparison.simulators import run_yade

PROBE = r"""
import json, sys
import numpy as np
from yade import O, utils, Vector3
from comparison.yade import engines as yc
from comparison.yade.callback import StateMismatch
from comparison.yade.model import ContactModel

def run(doc):
    O.reset()
    model = ContactModel("sjkr2", 2.0e6, 0.4, 0.3, friction_cap="hertz_minus_cohesion")
    pmat = O.materials.append(yc.frict_mat(model, 5e7, 0.25, 2500.0, wall=False))
    wmat = O.materials.append(yc.frict_mat(model, 2e8, 0.25, 7800.0, wall=True))
    rng = np.random.default_rng(4)
    R = 1.0e-3
    ids = []
    for k in range(40):
        # pressed together and onto the floor: overlaps of 1-5 % of a radius
        x, y, z = (k % 4) * 1.95 * R, ((k // 4) % 3) * 1.95 * R, R * (0.96 + 1.95 * (k // 12))
        b = utils.sphere((x + 1e-5 * rng.random(), y, z), R * (0.97 + 0.03 * rng.random()),
                         material=pmat)
        b.state.vel = Vector3(*(0.05 * rng.normal(size=3)))
        b.state.angVel = Vector3(*(20.0 * rng.normal(size=3)))
        ids.append(O.bodies.append(b))
    floor = [O.bodies.append(utils.facet(t, fixed=True, material=wmat)) for t in (
        [(-0.01, -0.01, 0.0), (0.02, -0.01, 0.0), (-0.01, 0.02, 0.0)],
        [(0.02, -0.01, 0.0), (0.02, 0.02, 0.0), (-0.01, 0.02, 0.0)])]
    for f in floor:  # the floor rises: the facets' states are read at every call
        O.bodies[f].state.vel = Vector3(0.0, 0.0, 0.05)
    radii = [O.bodies[i].shape.radius for i in ids]
    engines, cb = yc.install(model, radii, facet_ids=floor, gravity=(0.0, 0.0, -9.81))
    O.engines = engines
    O.dt = 2e-7
    if doc["blocked"]:
        O.bodies[3].state.blockedDOFs = "z"
    if doc["fixed"]:  # not dynamic: YADE moves it by its own velocity and spin only
        fixed = O.bodies[ids[7]]
        fixed.dynamic = False
        fixed.state.vel = Vector3(0.01, 0.0, 0.02)
        fixed.state.angVel = Vector3(5.0, 0.0, 0.0)
    if doc["damping"]:
        [e for e in O.engines if type(e).__name__ == "NewtonIntegrator"][0].damping = 0.2
    out = {"states": [], "error": None}
    try:
        if doc["predict"]:
            cb.predict_states(check_every=7)
        for step in range(doc["steps"]):
            if step == doc["kick_at"]:
                O.bodies[5].state.vel = O.bodies[5].state.vel + Vector3(0.0, 0.0, 0.01)
                if doc["invalidate"]:
                    cb.invalidate()
            O.step()
            seen = out.setdefault("seen", [0, 0, 0])
            seen[:] = [max(seen[0], cb.touching), max(seen[1], cb.facets.touching),
                       max(seen[2], cb.sliding)]
            out["states"].append([[*O.bodies[i].state.pos, *O.bodies[i].state.vel,
                                   *O.bodies[i].state.angVel] for i in ids])
    except ValueError as err:
        out["error"] = ["ValueError", str(err), O.iter]
    except RuntimeError as err:  # raised inside the PyRunner: YADE re-raises its traceback
        name = StateMismatch.__name__ if StateMismatch.__name__ in str(err) else "RuntimeError"
        out["error"] = [name, str(err), O.iter]
    out["stats"] = cb.stats()
    return out


print("PROBE_JSON " + json.dumps([run(doc) for doc in json.load(open(sys.argv[1]))]))
"""


def _probes(tmp_path: Path, name: str, *runs: dict) -> list[dict]:
    """Each of ``runs`` (keys of :data:`DEFAULTS`) from a fresh scene, in one yade process."""
    work = tmp_path / name
    work.mkdir()
    (work / "doc.json").write_text(json.dumps([{**DEFAULTS, **r} for r in runs]))
    (work / "probe.py").write_text(PROBE)
    log = work / "yade.log"
    outcome = run_yade(work / "probe.py", [str(work / "doc.json")], work, log=log, timeout=600)
    text = log.read_text(errors="replace")
    assert outcome.returncode == 0, text[-3000:]
    line = next(ln for ln in text.splitlines() if ln.startswith("PROBE_JSON "))
    return json.loads(line.split(" ", 1)[1])


#: One run of the probe: predicted or read, steps, the kick of sphere 5 (step, or -1), and
#: whether the callback is told; a sphere not dynamic; blocked DOFs or numerical damping
#: (to be refused).
DEFAULTS = {"predict": False, "steps": 300, "kick_at": -1, "invalidate": False,
            "fixed": False, "blocked": False, "damping": False}


@pytest.mark.yade
def test_predicted_states_are_yades_bit_for_bit(tmp_path):
    read, predicted, read_fixed, predicted_fixed = _probes(
        tmp_path, "runs", {}, {"predict": True}, {"fixed": True}, {"predict": True, "fixed": True}
    )
    assert read["error"] is None and predicted["error"] is None
    stats = predicted["stats"]
    assert read["stats"]["predicted_calls"] == 0
    # every call but the first and each 7th read nothing of the spheres
    assert stats["predicted_calls"] == 300 - 1 - 299 // 7
    # the heap is busy: contacts between spheres and with the floor, some sliding
    contacts, on_floor, sliding = predicted["seen"]
    assert contacts > 40 and on_floor >= 12 and sliding > 0
    assert predicted["states"] == read["states"]  # floats through JSON: every bit
    assert predicted["states"][0] != predicted["states"][-1]
    # one sphere not dynamic, moving through the heap at its own velocity: followed too
    assert read_fixed["error"] is None and predicted_fixed["error"] is None
    assert predicted_fixed["stats"]["predicted_calls"] == stats["predicted_calls"]
    assert predicted_fixed["states"] == read_fixed["states"]
    first, last = read_fixed["states"][0][7], read_fixed["states"][-1][7]
    assert last[3:] == first[3:] and last[2] > first[2]  # its v and ω kept, it moved
    assert read_fixed["states"] != read["states"]


@pytest.mark.yade
def test_a_state_changed_behind_the_callbacks_back_is_caught_and_refused_scenes(tmp_path):
    kick = {"steps": 60, "kick_at": 10}
    caught, told, unpredicted, blocked, damped = _probes(
        tmp_path, "runs", {**kick, "predict": True}, {**kick, "predict": True, "invalidate": True},
        kick, {"predict": True, "steps": 3, "blocked": True},
        {"predict": True, "steps": 3, "damping": True},
    )
    name, message, at = caught["error"]
    assert name == "StateMismatch"
    assert at == 14  # the first check after the kick: the 14th call (calls 0, 7, 14, ...)
    assert "sphere body 5's position" in message and "invalidate()" in message
    assert told["error"] is None
    assert told["states"] == unpredicted["states"]
    # a scene the prediction cannot follow
    for out, what in ((blocked, "some of its DOFs blocked"), (damped, "damping 0.2")):
        name, message, _ = out["error"]
        assert name == "ValueError" and "cannot predict the sphere states" in message
        assert what in message
