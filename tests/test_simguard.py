"""The simulator guard itself (tests/simguard.py), on an inner pytest session.

The inner sessions start fake simulators (``COHESION_STUDY_YADE`` and
``COHESION_STUDY_LIGGGHTS`` point at ``true`` before the guard wraps them) or are
refused before anything starts: no real simulator runs here.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from dataclasses import dataclass

import pytest
from conftest import ROOT

INNER = '''
import subprocess
import sys
from pathlib import Path

import pytest

from comparison import simulators
from comparison.campaigns import batch


def _yade(tmp_path):
    return simulators.run_yade(Path("x.py"), [], tmp_path, log=tmp_path / "log").returncode


def _liggghts_in_a_child(tmp_path):
    code = ("from pathlib import Path; from comparison import simulators; "
            "import sys; p = Path(sys.argv[1]); "
            "sys.exit(simulators.run_liggghts(p / 'in', p, log=p / 'log').returncode)")
    return subprocess.run([sys.executable, "-c", code, str(tmp_path)]).returncode


def test_unmarked_yade(tmp_path):
    assert _yade(tmp_path) == 97  # refused: the real (here: fake) yade never starts


def test_unmarked_liggghts_in_a_subprocess(tmp_path):
    assert _liggghts_in_a_child(tmp_path) == 97


def test_unmarked_yade_batch(tmp_path):
    table = tmp_path / "yade-batch.table"
    table.write_text("description jobdir\\n")
    assert batch.run_batch(table, timeout=60) == 97


def test_unmarked_and_pure():
    assert simulators.simulator_env("yade")["OMP_NUM_THREADS"] == "1"


@pytest.mark.yade
def test_marked_yade(tmp_path):
    assert _yade(tmp_path) == 0


@pytest.mark.liggghts
def test_marked_liggghts_in_a_subprocess(tmp_path):
    assert _liggghts_in_a_child(tmp_path) == 0


@pytest.mark.yade
def test_marked_but_idle():
    pass


@pytest.mark.yade
@pytest.mark.liggghts
def test_marked_both_starts_one(tmp_path):
    assert _yade(tmp_path) == 0


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    return _yade(tmp_path_factory.mktemp("ran"))


@pytest.mark.yade
def test_first_user_of_a_fixture_that_ran_yade(ran):
    assert ran == 0


@pytest.mark.yade
def test_second_user_of_a_fixture_that_ran_yade(ran):
    assert ran == 0
'''


@dataclass(frozen=True)
class Inner:
    """The inner session's exit status and output (``-rA``: every outcome is listed)."""

    ret: int
    text: str

    @property
    def lines(self) -> list[str]:
        return self.text.splitlines()


@pytest.fixture(scope="module")
def inner(tmp_path_factory: pytest.TempPathFactory) -> Inner:
    root = tmp_path_factory.mktemp("inner")
    (root / "test_inner.py").write_text(INNER)
    true = shutil.which("true")
    assert true
    env = {**os.environ, "COHESION_STUDY_YADE": true, "COHESION_STUDY_LIGGGHTS": true,
           "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests"),
                                          os.environ.get("PYTHONPATH", "")])}
    env.pop("COHESION_STUDY_SIMGUARD", None)
    res = subprocess.run([sys.executable, "-m", "pytest", "-p", "simguard", "-rA", "-vv",
                          "-p", "no:cacheprovider", "test_inner.py"], cwd=root, env=env,
                         capture_output=True, text=True, timeout=600)
    return Inner(res.returncode, res.stdout + res.stderr)


def _outcomes(res: Inner) -> dict[str, list[str]]:
    """{test name: the short-summary words of it} (PASSED, FAILED, ERROR)."""
    found: dict[str, list[str]] = {}
    for line in res.lines:
        words = line.split(" ", 2)
        if len(words) >= 2 and words[0] in ("PASSED", "FAILED", "ERROR") and "::" in words[1]:
            found.setdefault(words[1].split("::")[-1], []).append(words[0])
    return found


def test_an_unmarked_start_fails_with_the_marker_to_add(inner: Inner):
    out = _outcomes(inner)
    text = inner.text
    for name, sim in (("test_unmarked_yade", "yade"),
                      ("test_unmarked_liggghts_in_a_subprocess", "liggghts"),
                      ("test_unmarked_yade_batch", "yade")):
        # the test body passed (it saw the refusal) and the guard errored at teardown
        assert out[name] == ["PASSED", "ERROR"], (name, text)
        assert f"ERROR test_inner.py::{name} - Failed: this test starts {sim}: " \
               f"mark it @pytest.mark.{sim}" in text
    assert out["test_unmarked_and_pure"] == ["PASSED"]


def test_a_marked_test_that_starts_its_simulator_passes(inner: Inner):
    out = _outcomes(inner)
    for name in ("test_marked_yade", "test_marked_liggghts_in_a_subprocess",
                 "test_first_user_of_a_fixture_that_ran_yade",
                 "test_second_user_of_a_fixture_that_ran_yade"):
        assert out[name] == ["PASSED"], (name, inner.text)


def test_a_marked_test_that_starts_nothing_is_reported(inner: Inner):
    out = _outcomes(inner)
    text = inner.text
    assert out["test_marked_but_idle"] == ["PASSED", "ERROR"], text
    assert "test_marked_but_idle - Failed: this test is marked @pytest.mark.yade but " \
           "starts no yade" in text
    assert out["test_marked_both_starts_one"] == ["PASSED", "ERROR"], text
    assert "test_marked_both_starts_one - Failed: this test is marked " \
           "@pytest.mark.liggghts but starts no liggghts" in text


def test_the_summary_counts_the_starts(inner: Inner):
    # refused: yade, liggghts, yade-batch; run: 2 yade (one in the fixture) + 1 in
    # test_marked_both_starts_one, 1 liggghts
    assert ("simulator starts: liggghts run 2, yade run 4, yade-batch run 1; 3 refused"
            in inner.lines), inner.text
    assert inner.ret == pytest.ExitCode.TESTS_FAILED


#: Two inner test files on two pytest-xdist workers, both using one session fixture made
#: with ``shared.once``: it starts (fake) YADE once, and both files' marked tests pass the
#: guard (the starts are replayed where the value is loaded).
SHARED_CONFTEST = '''
import time
from pathlib import Path

import pytest
from shared import once

from comparison import simulators


def _make(folder):
    with open(Path(__file__).parent / "made.txt", "a") as fh:
        fh.write(str(folder) + "\\n")
    time.sleep(1.0)  # long enough for the other worker to come and wait
    log = folder / "log"
    return simulators.run_yade(Path("x.py"), [], folder, log=log).returncode, str(folder)


@pytest.fixture(scope="session")
def made(tmp_path_factory):
    return once(tmp_path_factory, "made", _make)
'''
SHARED_TEST = '''
import pytest


@pytest.mark.yade
def test_uses_it(made):
    assert made[0] == 0
'''


def test_a_session_value_shared_by_two_workers_is_made_once(tmp_path):
    for name in ("test_a.py", "test_b.py"):
        (tmp_path / name).write_text(SHARED_TEST)
    (tmp_path / "conftest.py").write_text(SHARED_CONFTEST)
    true = shutil.which("true")
    assert true
    env = {**os.environ, "COHESION_STUDY_YADE": true,
           "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests"),
                                          os.environ.get("PYTHONPATH", "")])}
    env.pop("COHESION_STUDY_SIMGUARD", None)
    res = subprocess.run([sys.executable, "-m", "pytest", "-p", "simguard", "-rA",
                          "-p", "no:cacheprovider", "-n", "2", "--dist", "loadfile",
                          "test_a.py", "test_b.py"], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=600)
    text = res.stdout + res.stderr
    assert res.returncode == 0, text
    assert "2 passed" in text
    made = (tmp_path / "made.txt").read_text().split()
    assert len(made) == 1, made
