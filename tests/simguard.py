"""The simulator guard: a test that starts YADE or LIGGGHTS carries its marker.

At the start of the session the guard writes three wrapper scripts, ``yade``,
``liggghts`` and ``yade-batch``, into a scratch directory, puts it first on
``PATH`` and points ``COHESION_STUDY_YADE`` / ``COHESION_STUDY_LIGGGHTS`` at the
wrappers. Whatever starts a simulator — ``comparison.simulators`` in the test
process, a ``cohesion-study`` subprocess, a process-pool or Dask worker,
``yade-batch`` and the ``yade`` it starts per table line — goes through a
wrapper, which appends one line to the session's start log (simulator, kind,
verdict, test id) and then either ``exec``\\ s the real simulator or refuses:

* before each test the guard sets ``COHESION_STUDY_TEST_ALLOWS`` to the test's
  markers (``yade``, ``liggghts``) and ``COHESION_STUDY_TEST_ID`` to its node id;
  a wrapper whose simulator is not allowed prints
  ``this test starts <sim>: mark it @pytest.mark.<sim>`` and exits with 97
  instead of starting it, and the test then errors at teardown with the same
  message (also when the test expected a failing simulator and passed);
* a test marked ``yade``/``liggghts`` that started no such simulator — neither
  itself nor through a module- or session-scoped fixture it uses that did
  (see :func:`pytest_fixture_setup`) — errors at teardown too: remove the
  marker, or the test does not test what it claims.

Version queries (``yade --version``, ``liggghts -h``) are simulator starts as
well. ``COHESION_STUDY_SIMGUARD=record`` only records (nothing is refused or
reported); the terminal summary always counts the starts of the session, and
``COHESION_STUDY_SIMGUARD_DUMP=FILE`` appends every start and, per test, the
simulators it started (itself or through its wider-scoped fixtures) to FILE.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections import Counter
from collections.abc import Generator
from dataclasses import dataclass
from pathlib import Path

import pytest

#: The simulators the guard wraps, each with the marker it needs.
WRAPPED = {"yade": "yade", "liggghts": "liggghts", "yade-batch": "yade"}
MARKERS = ("yade", "liggghts")
ALLOWS = "COHESION_STUDY_TEST_ALLOWS"
TEST_ID = "COHESION_STUDY_TEST_ID"
STARTS = "COHESION_STUDY_TEST_STARTS"
MODE = "COHESION_STUDY_SIMGUARD"
#: A file the guard appends every start and, per test, the simulators it needs to.
DUMP = "COHESION_STUDY_SIMGUARD_DUMP"
#: Exit status of a refused start.
REFUSED = 97

WRAPPER = """#!/bin/sh
# written by tests/simguard.py: records the start, then runs {real} or refuses
kind=run
case "${{1-}}" in --version|-h) kind=version;; esac
case ",${{{allows}-}}," in
  *,{marker},*) verdict=allowed;;
  *) verdict=refused;;
esac
[ "${{{mode}-}}" = record ] && verdict=allowed
printf '%s\\t%s\\t%s\\t%s\\n' {name} "$kind" "$verdict" "${{{test_id}-?}}" >> {log}
if [ "$verdict" = refused ]; then
  echo "cohesion-study tests: this test starts {marker}: mark it @pytest.mark.{marker}" \\
       "(${{{test_id}-?}})" >&2
  exit {refused}
fi
exec {real} "$@"
"""

#: yade-batch is a Python script that :mod:`comparison.campaigns.batch` runs as
#: Python source in its loopback launcher (it reads the shebang and ``exec``\ s the
#: file): its wrapper is Python too, and ``exec``\ s the real one the same way.
PY_WRAPPER = """{shebang}
# written by tests/simguard.py: records the start, then runs {real!r} or refuses
import os as _os
import sys as _sys

_allowed = "{marker}" in _os.environ.get("{allows}", "").split(",") \\
    or _os.environ.get("{mode}") == "record"
_test = _os.environ.get("{test_id}", "?")
with open({log!r}, "a") as _fh:
    _fh.write("{name}\\trun\\t%s\\t%s\\n" % ("allowed" if _allowed else "refused", _test))
if not _allowed:
    print("cohesion-study tests: this test starts {marker}: mark it @pytest.mark.{marker} "
          "(%s)" % _test, file=_sys.stderr)
    _sys.exit({refused})
__file__ = _sys.argv[0] = {real!r}
with open(__file__) as _fh:
    _code = compile(_fh.read(), __file__, "exec")
del _fh
exec(_code)
"""


@dataclass(frozen=True)
class Start:
    """One line of the start log."""

    name: str
    kind: str  # run, version, or shared (replayed: another worker's, see replay)
    verdict: str  # allowed or refused
    test: str

    @property
    def marker(self) -> str:
        return WRAPPED[self.name]


class Guard:
    """The session's wrappers and start log."""

    def __init__(self) -> None:
        self.dir = Path(tempfile.mkdtemp(prefix="cohesion-study-simguard-"))
        self.log = self.dir / "starts.tsv"
        self.log.touch()
        self.saved = {k: os.environ.get(k) for k in
                      ("PATH", "COHESION_STUDY_YADE", "COHESION_STUDY_LIGGGHTS",
                       ALLOWS, TEST_ID, STARTS)}
        #: (baseid, argname) of a wider-scoped fixture -> the markers its setup started.
        self.fixtures: dict[tuple[str, str], set[str]] = {}
        bindir = self.dir / "bin"
        bindir.mkdir()
        for name, marker in WRAPPED.items():
            override = os.environ.get(f"COHESION_STUDY_{name.upper()}") if "-" not in name \
                else None
            real = override or shutil.which(name)
            if not real:
                continue  # missing stays missing: the "not found" paths still work
            path = bindir / name
            if name == "yade-batch":
                with open(real) as fh:
                    shebang = fh.readline().rstrip("\n")
                text = PY_WRAPPER.format(
                    shebang=shebang, real=real, allows=ALLOWS, marker=marker, mode=MODE,
                    name=name, test_id=TEST_ID, log=str(self.log), refused=REFUSED)
            else:
                text = WRAPPER.format(
                    real=_sh(real), allows=ALLOWS, marker=marker, mode=MODE, name=name,
                    test_id=TEST_ID, log=_sh(str(self.log)), refused=REFUSED)
            path.write_text(text)
            path.chmod(0o755)
            if "-" not in name:
                os.environ[f"COHESION_STUDY_{name.upper()}"] = str(path)
        os.environ["PATH"] = os.pathsep.join([str(bindir), os.environ.get("PATH", "")])
        os.environ[STARTS] = str(self.log)
        self.between("(outside a test)")

    def between(self, where: str) -> None:
        os.environ[ALLOWS] = ""
        os.environ[TEST_ID] = where

    def enter(self, item: pytest.Item) -> int:
        os.environ[ALLOWS] = ",".join(m for m in MARKERS if item.get_closest_marker(m))
        os.environ[TEST_ID] = item.nodeid
        return self.offset()

    def offset(self) -> int:
        return self.log.stat().st_size

    def starts(self, since: int = 0) -> list[Start]:
        with open(self.log, "rb") as fh:
            fh.seek(since)
            lines = fh.read().decode().splitlines()
        return [Start(*line.split("\t", 3)) for line in lines if line.count("\t") == 3]

    def restore(self) -> None:
        for key, value in self.saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        shutil.rmtree(self.dir, ignore_errors=True)


def _sh(text: str) -> str:
    return "'" + text.replace("'", "'\\''") + "'"


_guard: Guard | None = None
_START = pytest.StashKey[int]()
_SKIPPED = pytest.StashKey[bool]()


def starts_since(offset: int) -> list[Start]:
    """The starts logged after ``offset`` (:func:`log_offset`) by the current test or
    fixture setup (e.g. a session fixture's, to :func:`replay` in another worker)."""
    if _guard is None:
        return []
    return [s for s in _guard.starts(offset) if s.test == os.environ.get(TEST_ID)]


def log_offset() -> int:
    """Where the start log ends now."""
    return _guard.offset() if _guard is not None else 0


def replay(starts: list[Start]) -> None:
    """Count ``starts``, made by another pytest-xdist worker for a fixture this worker
    shares with it (``tests/shared.py``), as the current test's or fixture's: logged
    with the kind ``shared`` (the session's summary counts them apart)."""
    if _guard is None:
        return
    test = os.environ.get(TEST_ID, "?")
    with open(_guard.log, "a") as fh:
        fh.writelines(f"{s.name}\tshared\t{s.verdict}\t{test}\n" for s in starts)


def recording_only() -> bool:
    return os.environ.get(MODE) == "record"


def pytest_configure(config: pytest.Config) -> None:
    global _guard
    known = config.getini("markers")
    for marker in MARKERS:  # registered in pyproject.toml; here for a session without it
        if not any(line.startswith(f"{marker}:") for line in known):
            config.addinivalue_line("markers", f"{marker}: runs the real {marker} simulator")
    _guard = Guard()


def pytest_unconfigure(config: pytest.Config) -> None:
    global _guard
    if _guard is not None:
        _guard.restore()
        _guard = None


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> Generator[None, object, object]:
    if _guard is not None:
        item.stash[_START] = _guard.enter(item)
    return (yield)


@pytest.hookimpl(wrapper=True)
def pytest_fixture_setup(fixturedef: pytest.FixtureDef, request: pytest.FixtureRequest
                         ) -> Generator[None, object, object]:
    """A module- or session-scoped fixture's starts count for every test that uses it."""
    before = _guard.offset() if _guard is not None else 0
    try:
        return (yield)
    finally:
        if _guard is not None and fixturedef.scope != "function":
            started = {s.marker for s in _guard.starts(before)
                       if s.test == os.environ.get(TEST_ID)}
            if started:
                _guard.fixtures.setdefault((fixturedef.baseid, fixturedef.argname),
                                           set()).update(started)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo
                              ) -> Generator[None, pytest.TestReport, pytest.TestReport]:
    report = yield
    if report.skipped or (report.when != "teardown" and report.failed):
        item.stash[_SKIPPED] = True  # a test that did not run to its end proves nothing
    return report


def _fixture_markers(item: pytest.Item) -> set[str]:
    found: set[str] = set()
    info = getattr(item, "_fixtureinfo", None)
    if info is None or _guard is None:
        return found
    for name in item.fixturenames:  # type: ignore[attr-defined]
        for fixturedef in info.name2fixturedefs.get(name, ()):
            found |= _guard.fixtures.get((fixturedef.baseid, fixturedef.argname), set())
    return found


@pytest.hookimpl(wrapper=True)
def pytest_runtest_teardown(item: pytest.Item, nextitem: pytest.Item | None
                            ) -> Generator[None, object, object]:
    result = yield
    if _guard is None or _START not in item.stash:
        return result
    mine = [s for s in _guard.starts(item.stash[_START]) if s.test == item.nodeid]
    _guard.between("(between tests)")
    refused = sorted({s.marker for s in mine if s.verdict == "refused"})
    started = {s.marker for s in mine} | _fixture_markers(item)
    dump = os.environ.get(DUMP)
    if dump:  # one line per test: the simulators it needs, the markers it has
        with open(dump, "a") as fh:
            fh.write("\t".join(("TEST", item.nodeid, ",".join(sorted(started)),
                                 ",".join(m for m in MARKERS if item.get_closest_marker(m))))
                     + "\n")
    if refused:
        pytest.fail("; ".join(f"this test starts {m}: mark it @pytest.mark.{m}"
                              for m in refused), pytrace=False)
    if recording_only() or item.stash.get(_SKIPPED, False):
        return result
    idle = [m for m in MARKERS if item.get_closest_marker(m) and m not in started]
    if idle:
        pytest.fail("; ".join(f"this test is marked @pytest.mark.{m} but starts no {m} "
                              "(nor does a wider-scoped fixture it uses): remove the marker"
                              for m in idle), pytrace=False)
    return result


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter, exitstatus: int,
                            config: pytest.Config) -> None:
    if _guard is None:
        return
    starts = _guard.starts()
    counts = Counter((s.name, s.kind) for s in starts)
    if not counts:
        return
    text = ", ".join(f"{name} {kind} {n}" for (name, kind), n in sorted(counts.items()))
    refused = sum(s.verdict == "refused" for s in starts)
    terminalreporter.write_line(f"simulator starts: {text}"
                                + (f"; {refused} refused" if refused else ""))
    dump = os.environ.get(DUMP)
    if dump:
        with open(dump, "a") as fh:
            fh.writelines("\t".join((s.name, s.kind, s.verdict, s.test)) + "\n"
                          for s in starts)
