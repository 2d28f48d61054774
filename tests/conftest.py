"""Shared fixtures: the repository's configs, a way to break them, the tiny campaign."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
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


#: The shared tiny campaign's selection: the tiny study's setup 17, two laws, both
#: simulators, its two seeds (8 jobs).
TINY_CAMPAIGN_SELECT = ("--setup", "17", "--law", "sjkr2", "--law", "linear")
#: The markers of a test that uses :func:`tiny_campaign` (it runs both simulators).
TINY_CAMPAIGN_MARKS = (pytest.mark.yade, pytest.mark.liggghts)


@dataclass(frozen=True)
class TinyCampaign:
    """The shared tiny campaign, run once per session. Read only: a test that must
    change a job (or the campaign) copies it first (``shutil.copytree``)."""

    study: Path
    out: Path
    #: The ``cohesion-study run ... --report`` that made it.
    run: subprocess.CompletedProcess[str]
    #: The :class:`listeners.Watch` that watched that run's process tree.
    watch: object

    def job(self, simulator: str, law: str = "linear", seed: int = 1) -> Path:
        """The job directory of ``simulator``, ``law`` and ``seed``."""
        for d in sorted(self.out.iterdir()):
            setup = d / "setup.json"
            if setup.is_file():
                spec = json.loads(setup.read_text())["spec"]
                if (spec["simulator"], spec["law"], spec["seed"]) == (simulator, law, seed):
                    return d
        raise AssertionError(f"no {simulator} {law} seed-{seed} job in {self.out}")


def watched(*args: object, cwd: Path = ROOT, timeout: float = 900
            ) -> tuple[subprocess.CompletedProcess[str], object]:
    """``cohesion-study ARGS`` in ``cwd`` under a :class:`listeners.Watch`; on a timeout
    its whole process group (pool workers, simulators) is killed before it re-raises."""
    from listeners import Watch

    cmd = [sys.executable, "-m", "comparison", *map(str, args)]
    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    with Watch(proc.pid) as watch:
        try:
            stdout, stderr = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            raise
    return subprocess.CompletedProcess(cmd, proc.returncode, stdout, stderr), watch


def _tree_state(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="session")
def tiny_campaign(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TinyCampaign]:
    """``cohesion-study run`` (process pool, 2 workers, ``--report``) of the tiny study's
    :data:`TINY_CAMPAIGN_SELECT`, watched by :class:`listeners.Watch`: once per run (for
    every pytest-xdist worker, ``shared.once``) for tests/test_campaign.py,
    test_loopback.py and test_stability.py. Mark its users with
    :data:`TINY_CAMPAIGN_MARKS`. At the end of each worker's session the campaign must
    be as the run left it: a test that changed it errors there."""
    from shared import once

    campaign = once(tmp_path_factory, "tiny_campaign", _tiny_campaign)
    before = _tree_state(campaign.out)
    yield campaign
    after = _tree_state(campaign.out)
    changed = sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))
    assert not changed, f"a test changed the shared tiny campaign: {changed[:10]}"


def _tiny_campaign(tmp: Path) -> TinyCampaign:
    from tiny import tiny_study

    study = tiny_study(tmp)
    out = tmp / "out"
    res, watch = watched("run", study, "--out", out, "--jobs", "2",
                         *TINY_CAMPAIGN_SELECT, "--report", "--no-progress", timeout=1800)
    assert res.returncode == 0, res.stdout + res.stderr
    return TinyCampaign(study, out, res, watch)


@dataclass(frozen=True)
class RunJob:
    """``cohesion-study run-job NAME`` run in the job's parent directory, watched."""

    jobdir: Path
    run: subprocess.CompletedProcess[str]
    watch: object


@pytest.fixture(scope="session")
def tiny_run_job(tiny_campaign: TinyCampaign,
                 tmp_path_factory: pytest.TempPathFactory) -> dict[str, RunJob]:
    """``run-job`` with a relative path (cwd: the jobs directory) of the tiny campaign's
    linear seed-1 job of each simulator, copied as ``prepare`` leaves it (its inputs
    only, no results): {simulator: RunJob}, once per run as :func:`tiny_campaign`. For
    test_loopback.py and test_campaign.py; mark its users with :data:`TINY_CAMPAIGN_MARKS`."""
    from shared import once

    return once(tmp_path_factory, "tiny_run_job",
                lambda tmp: _tiny_run_job(tiny_campaign, tmp))


def _tiny_run_job(tiny_campaign: TinyCampaign, tmp: Path) -> dict[str, RunJob]:
    from comparison.layout import INPUT_FILES, SETUP_FILE

    done = {}
    for simulator in ("liggghts", "yade"):
        shared = tiny_campaign.job(simulator)
        out = tmp / f"run_job_{simulator}"
        (out / shared.name).mkdir(parents=True)
        for name in (SETUP_FILE, *INPUT_FILES):
            shutil.copy(shared / name, out / shared.name / name)
        res, watch = watched("run-job", shared.name, cwd=out)
        done[simulator] = RunJob(out / shared.name, res, watch)
    return done
