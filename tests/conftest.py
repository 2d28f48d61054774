"""Shared fixtures: the repository's configs and a way to break them."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

#: The simulator guard (tests/simguard.py): a test that starts YADE or LIGGGHTS is marked.
pytest_plugins = ["simguard"]

ROOT = Path(__file__).resolve().parent.parent
STUDY = ROOT / "configs" / "study_2018.yaml"
DEMO = ROOT / "configs" / "demo.yaml"
#: The study the tiny test studies are derived from (setups 16 and 17, per-simulator
#: creation): a fixed test file, so that the tests do not move with the demo.
TEMPLATE = ROOT / "tests" / "data" / "study_template.yaml"
#: The shipped configs' ``process.settling`` block (settle until rest).
SETTLING_BLOCK = re.compile(r"^  settling:[^\n]*\n(?:    [^\n]*\n)+", re.M)
#: The fixed-time settling line the configs had before it; the tiny test studies
#: derived from TEMPLATE start from it (their own settling times replace 0.1).
FIXED_SETTLING = ("  settling_time: 0.1            # creation/settling before the punch moves "
                  "(not in the paper)\n")


def retimed(setup: dict, dt: float) -> dict:
    """``setup`` (a setup.json) at timestep ``dt``, as a prepare at ``dt`` derives it:
    ``derived.settling``'s steps scaled and the step plan (``derived.step_plan``)
    recomputed, so that both backends accept it."""
    from comparison.inputs.stepplan import with_step_plan

    ratio = setup["spec"]["timestep"] / dt
    settling = dict(setup["derived"]["settling"])
    for key in ("check_every", "first_check", "max_step"):
        settling[key] = max(1, round(settling[key] * ratio))
    return with_step_plan({**setup, "spec": {**setup["spec"], "timestep": dt},
                           "derived": {**setup["derived"], "settling": settling}})


def fixed_settling(text: str) -> str:
    """A study text whose settling-until-rest block is the fixed 0.1 s settling line."""
    new, n = SETTLING_BLOCK.subn(FIXED_SETTLING, text)
    assert n == 1, "no process.settling block"
    return new


@pytest.fixture(scope="session")
def study():
    from comparison.config.study import load_study

    return load_study(STUDY)


@pytest.fixture
def broken(tmp_path):
    """``broken(old, new)`` writes the study with ``old`` replaced by ``new`` once."""

    def make(old: str, new: str, base: Path = STUDY) -> Path:
        text = base.read_text()
        assert text.count(old) >= 1, f"{old!r} not in {base.name}"
        path = tmp_path / "broken.yaml"
        path.write_text(text.replace(old, new, 1))
        return path

    return make


def assert_located(err, path: Path, key: str, words: str) -> None:
    """An input error names the file, a line, the key, and says ``words`` (message or fix)."""
    assert err.file == str(path)
    assert err.key == key
    assert words in err.message + (err.fix or "")
    assert err.line is not None and err.line >= 1
    assert f"{path}:{err.line}: key '{key}'" in err.render()
