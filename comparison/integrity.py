"""Job directories whose content is checked against their record before it is trusted.

A job directory is named by its id, the first 16 hex digits of the SHA-256 of
the canonical JSON of ``setup.json``'s ``spec`` (:func:`comparison.io.content_id`).
On top of that:

* ``prepare`` records in ``setup.json`` under ``integrity`` the SHA-256 of each
  input file (``particles.txt``, the three STL files) and of ``setup.json``
  itself (its canonical JSON without the ``integrity`` key);
* every ``results.json`` carries ``record_sha256`` (the SHA-256 of its own
  canonical JSON without that key) and ``outputs_sha256`` (``timeseries.csv``).

:func:`verify_inputs` and :func:`verify_results` re-hash and raise
:class:`TamperedJob` (an :class:`~comparison.config.errors.InputError`, exit 2) on any
difference, naming the file and what to do. ``run``, ``prepare``,
``batch-table``, ``run-job``, ``reproduce``, ``collect`` and ``report`` call
them before they use a directory. These digests carry no secret: they catch an edited, truncated or
swapped file, not someone who re-computes them on purpose — that is what
``reproduce`` (a re-run compared bitwise) is for.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from comparison.config.errors import InputError
from comparison.io import canonical_json, content_id, write_json_atomic
from comparison.layout import (
    INPUT_FILES,
    OPTIONAL_INPUT_FILES,
    OUTPUT_FILES,
    RESULTS_FILE,
    SETUP_FILE,
)

INTEGRITY_KEY = "integrity"
RECORD_KEY = "record_sha256"
OUTPUTS_KEY = "outputs_sha256"


class TamperedJob(InputError):
    """A job directory whose content does not match its id or its recorded hashes."""


def sha256_bytes(data: bytes) -> str:
    """Hex SHA-256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    return sha256_bytes(Path(path).read_bytes())


def _record_digest(obj: dict[str, Any], key: str) -> str:
    return sha256_bytes(canonical_json({k: v for k, v in obj.items() if k != key}).encode())


def seal_setup(setup: dict[str, Any], files: dict[str, str]) -> dict[str, Any]:
    """``setup`` with its ``integrity`` block for the rendered input ``files`` (name: text)."""
    plain = {k: v for k, v in setup.items() if k != INTEGRITY_KEY}
    hashes = {name: sha256_bytes(files[name].encode())
              for name in (*INPUT_FILES, *OPTIONAL_INPUT_FILES) if name in files}
    return {**plain, INTEGRITY_KEY: {"files": hashes,
                                     "setup": _record_digest(plain, INTEGRITY_KEY)}}


def seal_results(jobdir: Path, res: dict[str, Any]) -> dict[str, Any]:
    """``res`` with ``outputs_sha256`` and ``record_sha256`` (computed last)."""
    res = {k: v for k, v in res.items() if k not in (RECORD_KEY, OUTPUTS_KEY)}
    res[OUTPUTS_KEY] = {name: sha256_file(Path(jobdir) / name) for name in OUTPUT_FILES
                        if (Path(jobdir) / name).is_file()}
    res[RECORD_KEY] = _record_digest(res, RECORD_KEY)
    return res


def write_results(jobdir: Path, res: dict[str, Any]) -> dict[str, Any]:
    """Seal ``res`` and write it as ``jobdir/results.json`` atomically; returns it sealed."""
    sealed = seal_results(jobdir, res)
    write_json_atomic(Path(jobdir) / RESULTS_FILE, sealed)
    res.update(sealed)
    return sealed


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise TamperedJob("file missing", file=str(path),
                          fix="prepare the job again or delete its directory") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise TamperedJob(f"unreadable: {err}", file=str(path),
                          fix="delete the job directory and prepare it again") from None
    if not isinstance(data, dict):
        raise TamperedJob("not a JSON object", file=str(path),
                          fix="delete the job directory and prepare it again")
    return data


def verify_inputs(jobdir: Path, *, legacy_ok: bool = False) -> dict[str, Any]:
    """Check ``setup.json`` and the input files against the directory's id; returns setup.

    ``legacy_ok``: accept a setup.json without an ``integrity`` block (prepared
    by an older version; ``prepare`` then checks the files against a fresh
    render and records the hashes).
    """
    jobdir = Path(jobdir)
    path = jobdir / SETUP_FILE
    if not path.exists():
        raise InputError("not a prepared job directory (no setup.json)", file=str(jobdir),
                         fix="run `cohesion-study prepare STUDY --out DIR` first")
    setup = _read_json(path)
    spec = setup.get("spec")
    again = content_id(spec) if isinstance(spec, dict) else None
    fix = "delete the directory and prepare the job again (`cohesion-study prepare`)"
    if again != jobdir.name or setup.get("job_id") != jobdir.name:
        raise TamperedJob(f"the spec hashes to {again}, the record says "
                          f"{setup.get('job_id')}, the directory is {jobdir.name}: the job "
                          "definition was edited", file=str(path), key="spec", fix=fix)
    block = setup.get(INTEGRITY_KEY)
    if block is None and legacy_ok:
        return setup
    if not isinstance(block, dict) or not isinstance(block.get("files"), dict):
        raise TamperedJob("no input hashes recorded (prepared by an older version, or "
                          "removed)", file=str(path), key=INTEGRITY_KEY,
                          fix="run `cohesion-study prepare STUDY --out DIR` again, which "
                          "records them")
    if block.get("setup") != _record_digest(setup, INTEGRITY_KEY):
        raise TamperedJob("setup.json was edited after prepare (its digest does not match)",
                          file=str(path), fix=fix)
    listed = set((setup.get("derived") or {}).get("files", {}).values())
    optional = [n for n in OPTIONAL_INPUT_FILES if n in listed or n in block["files"]]
    for name in (*INPUT_FILES, *optional):
        expected = block["files"].get(name)
        file = jobdir / name
        if expected is None:
            raise TamperedJob(f"no hash recorded for {name}", file=str(path),
                              key=f"{INTEGRITY_KEY}.files", fix=fix)
        if not file.is_file():
            raise TamperedJob("input file missing", file=str(file), fix=fix)
        if sha256_file(file) != expected:
            raise TamperedJob("input file changed after prepare (SHA-256 differs from "
                              "setup.json)", file=str(file), fix=fix)
    return setup


def verify_results(jobdir: Path) -> dict[str, Any]:
    """Check ``results.json`` (and ``timeseries.csv``) against their digests; returns it."""
    jobdir = Path(jobdir)
    path = jobdir / RESULTS_FILE
    res = _read_json(path)
    fix = f"delete {path} to run the job again"
    if res.get(RECORD_KEY) is None:
        raise TamperedJob("no record digest (written by an older version, or removed)",
                          file=str(path), key=RECORD_KEY, fix=fix)
    if res[RECORD_KEY] != _record_digest(res, RECORD_KEY):
        raise TamperedJob("results.json was edited after the run (its digest does not "
                          "match)", file=str(path), key=RECORD_KEY, fix=fix)
    if res.get("job_id", jobdir.name) != jobdir.name:
        raise TamperedJob(f"results of job {res.get('job_id')} in directory {jobdir.name}",
                          file=str(path), key="job_id", fix=fix)
    for name, expected in (res.get(OUTPUTS_KEY) or {}).items():
        file = jobdir / name
        if not file.is_file() or sha256_file(file) != expected:
            raise TamperedJob("output file changed or missing after the run",
                              file=str(file), fix=fix)
    return res


def verify_jobdir(jobdir: Path) -> dict[str, Any]:
    """Inputs, and results when the job has finished; returns setup.json."""
    setup = verify_inputs(jobdir)
    if (Path(jobdir) / RESULTS_FILE).exists():
        verify_results(jobdir)
    return setup
