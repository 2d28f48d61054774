"""YADE vs LIGGGHTS wall time on one die-compaction setup, per law, side by side.

Runs setup 16 (MP, seed 1; ``--quick``: setup 17, the same process at 5x the punch
speed, 100 000 instead of 200 000 steps) of ``configs/study_2018.yaml`` once in
LIGGGHTS and once in YADE for every law of the study (``--laws`` to choose, e.g.
``none``), all through :func:`comparison.backends.run_job`, one job at a time
(nothing else should run meanwhile), and prints the wall times and the ratio
YADE/LIGGGHTS per law (target <= 3 for setup 16 MP).

YADE also runs with its contact surfaces taken straight from the STL files
(``compaction.py --surfaces stl``, run through :func:`comparison.simulators.run_yade`
and measured with :func:`comparison.measure.results.measure`), once per ``--axial`` value of
``geometry.axial_divisions`` (the die wall split into rings: the same surface with
shorter facets and tighter bounding boxes). The default surfaces (one plane facet per
punch and per side of the die) do not depend on ``axial_divisions``.

Usage::

    .venv/bin/python bench/compaction_speed.py [--quick] [--laws none sjkr sjkr2 linear]
        [--axial 1 4 8] [--threads 1] [--out out/bench_compaction] [--reuse]

Writes the prepared jobs and ``summary.json`` under ``--out``; ``--reuse`` keeps jobs
that already have an ok ``results.json`` (to re-print a table).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from comparison import jobs, simulators  # noqa: E402
from comparison.backends import RunOptions, run_job  # noqa: E402
from comparison.config.errors import SimulationFailed  # noqa: E402
from comparison.config.study import load_study  # noqa: E402
from comparison.inputs.stepplan import step_plan_of  # noqa: E402
from comparison.layout import YADE_LOG_FILE as LOG_FILE  # noqa: E402
from comparison.layout import YADE_RUN_FILE as RUN_FILE  # noqa: E402
from comparison.liggghts import io as liggghts_io  # noqa: E402
from comparison.measure import results  # noqa: E402
from comparison.yade.exits import failure_reason  # noqa: E402
from comparison.yade_backend import compaction as yade_backend  # noqa: E402

STUDY = ROOT / "configs" / "study_2018.yaml"
TIMEOUT = 12 * 3600.0


_PART = re.compile(r"^(Pair|Neigh|Comm|Outpt|Modify|Other)\s+time \(%\) = (\S+)", re.M)


def stage_of_step(setup: dict[str, Any], step: int) -> str:
    """The stage (settling, compaction, retraction, rest) a step starts in: the job's
    step plan (``derived.step_plan``) with settling ending as planned."""
    stages = step_plan_of(setup).stage_steps()
    for name, (_, last) in stages.items():
        if step < last:
            return name
    return list(stages)[-1]


def liggghts_breakdown(jobdir: Path) -> dict[str, Any]:
    """LIGGGHTS's own timing table of every ``run`` (Pair, Neigh, Comm, Outpt, Other),
    summed, and the wall time and steps of each stage."""
    setup = json.loads((jobdir / "setup.json").read_text())
    text = (jobdir / liggghts_io.LOG).read_text()
    res = json.loads((jobdir / results.RESULTS_FILE).read_text())
    # a job that starts from a settled bed (creation shared) starts after the settling
    settled = "settle_dir" in res
    step = step_plan_of(setup).settled_step() if settled else 0
    parts: dict[str, float] = {}
    stages: dict[str, dict[str, float]] = {}
    loops = list(liggghts_io.LOOP_TIME.finditer(text))
    for k, m in enumerate(loops):
        seconds, n = float(m.group(1)), int(m.group(2))
        end = loops[k + 1].start() if k + 1 < len(loops) else len(text)
        for name, value in _PART.findall(text[m.end() : end]):
            parts[name] = parts.get(name, 0.0) + float(value)
        if n > 1:  # (a one-step run with dt = 0 starts a job from a settled bed)
            st = stages.setdefault(stage_of_step(setup, step), {"seconds": 0.0, "steps": 0})
            st["seconds"] += seconds
            st["steps"] += n
            step += n
    return {"parts": parts, "stages": stages}


def yade_breakdown(jobdir: Path) -> dict[str, Any]:
    """YADE's engine timings (``O.timingEnabled``), the callback split into bulk reads,
    per-contact reads/writes, numpy and force application, and the stage times."""
    run = json.loads((jobdir / results.RAW_DIR / RUN_FILE).read_text())
    parts = {name: e["seconds"] for name, e in run["engines"].items()}
    cb = run.get("callback") or {}
    split = cb.get("split_seconds") or {}
    return {"parts": parts, "callback_split": split, "stages": run.get("stages", {})}


def print_breakdown(rows: dict[str, dict[str, Any]]) -> None:
    """Share of each part of a step, and steps per second per stage."""
    print("\nwhere the time goes (share of the run's step time; YADE: O.timingEnabled per")
    print("engine, the callback [cohesion_before + cohesion] split into bulk reads,")
    print("per-contact reads/writes, numpy and addF/addT; LIGGGHTS: its own timing table)")
    for law, r in rows.items():
        for column in ("liggghts", "yade", "yade_plain"):
            b = r.get(column, {}).get("breakdown")
            if not b:
                continue
            total = sum(b["parts"].values()) or 1.0
            parts = "  ".join(f"{k} {100 * v / total:.0f}%" for k, v in b["parts"].items())
            print(f"{law:8s} {column:10s} {parts}")
            split = b.get("callback_split")
            if split:
                cb = sum(split.values()) or 1.0
                print(f"{'':18s} callback: " + "  ".join(
                    f"{k} {100 * v / cb:.0f}%" for k, v in split.items()))  # fmt: skip
            stages = "  ".join(
                f"{k} {v['steps'] / v['seconds']:.0f}" for k, v in b["stages"].items()
                if v["seconds"] > 0
            )  # fmt: skip
            print(f"{'':18s} steps/s: {stages}")


def study_variant(
    study: Path, out: Path, axial: int, laws: list[str] | None, *, plain: bool = False
) -> Path:
    """The study with ``axial_divisions`` and (optionally) the law list replaced.

    ``plain``: YADE's own Hertz–Mindlin with no callback (law ``none``, the normal force
    clipped, YADE's shear history), the reference of the YADE/LIGGGHTS ratios.
    """
    text = study.read_text()
    if plain:
        laws = ["none"]
        text, n = re.subn(
            r"^interactions:.*$",
            "interactions:\n  clip_normal_force: true\n  yade_secant_shear: false",
            text, count=1, flags=re.M,
        )  # fmt: skip
        if n != 1:
            raise SystemExit(f"{study}: no interactions section")
    text, n = re.subn(r"axial_divisions: *\d+", f"axial_divisions: {axial}", text, count=1)
    if n != 1:
        raise SystemExit(f"{study}: no geometry.axial_divisions key")
    if laws:
        text, n = re.subn(
            r"^laws: *\[[^\]]*\]", f"laws: [{', '.join(laws)}]", text, count=1, flags=re.M
        )
        if n != 1:
            raise SystemExit(f"{study}: no top-level laws list")
    path = out / f"study_ax{axial}{'_plain' if plain else ''}.yaml"
    path.write_text(text)
    return path


def _reused(jobdir: Path, reuse: bool) -> dict[str, Any] | None:
    res_file = jobdir / results.RESULTS_FILE
    if reuse and res_file.exists():
        res = json.loads(res_file.read_text())
        if res.get("status") == "ok":
            return res
    return None


def run_default(jobdir: Path, threads: int, reuse: bool) -> dict[str, Any]:
    """A job through run_job (either simulator)."""
    return _reused(jobdir, reuse) or run_job(jobdir, RunOptions(threads=threads, timeout=TIMEOUT))


def run_yade_stl(jobdir: Path, threads: int, reuse: bool) -> dict[str, Any]:
    """A YADE job with ``--surfaces stl``, measured as run_job would."""
    done = _reused(jobdir, reuse)
    if done:
        return done
    setup = json.loads((jobdir / "setup.json").read_text())
    raw = jobdir / results.RAW_DIR
    shutil.rmtree(raw, ignore_errors=True)
    raw.mkdir()
    log = jobdir / LOG_FILE
    info: dict[str, Any] = {}

    def measured() -> dict[str, Any]:
        out = simulators.run_yade(
            yade_backend.SCRIPT,
            [str(jobdir), "--surfaces", "stl"],
            jobdir,
            log=log,
            timeout=TIMEOUT,
            threads=threads,
        )
        if out.returncode != 0:
            raise SimulationFailed(failure_reason(log, out.returncode), log=str(log))
        run = json.loads((raw / RUN_FILE).read_text())
        info.update({
            "simulator_version": simulators.version("yade"),
            "wall_time": out.wall_time,
            "n_steps": run["n_steps"],
            "surfaces": "stl",
        })
        return results.measure(jobdir, setup, info)

    return results.results_or_failure(jobdir, setup, info, measured)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="setup 17 instead of 16")
    p.add_argument("--laws", nargs="+", help="laws to run (default: the study's)")
    p.add_argument(
        "--axial",
        nargs="*",
        type=int,
        default=[1, 4, 8],
        help="axial_divisions of the YADE --surfaces stl runs (none: skip them)",
    )
    p.add_argument("--threads", type=int, default=1, help="YADE OpenMP threads")
    p.add_argument("--out", type=Path, default=ROOT / "out" / "bench_compaction")
    p.add_argument("--reuse", action="store_true", help="keep finished ok jobs")
    p.add_argument("--study", type=Path, default=STUDY, help="study file (for smoke tests)")
    p.add_argument("--no-liggghts", action="store_true", help="YADE only")
    args = p.parse_args(argv)
    setup_id = 17 if args.quick else 16
    args.out.mkdir(parents=True, exist_ok=True)

    # (column, simulator, axial_divisions, runner, jobs directory, plain)
    variants = [] if args.no_liggghts else [
        ("liggghts", "liggghts", 1, run_default, "jobs", False)]  # fmt: skip
    variants.append(("yade", "yade", 1, run_default, "jobs", False))
    # plain YADE: no law, YADE's facets, no callback (the reference of the ratios)
    variants.append(("yade_plain", "yade", 1, run_yade_stl, "jobs_plain", True))
    variants += [
        (f"yade_stl_ax{a}", "yade", a, run_yade_stl, f"jobs_stl_ax{a}", False)
        for a in args.axial
    ]
    rows: dict[str, dict[str, Any]] = {}
    for column, sim, axial, runner, where, plain in variants:
        study = load_study(study_variant(args.study, args.out, axial, args.laws, plain=plain))
        sel = jobs.select(
            jobs.expand(study), setup=[setup_id], psd=["MP"], seed=[study.seeds[0]],
            simulator=[sim],
        )  # fmt: skip
        for job, jobdir, _ in jobs.prepare(sel, args.out / where):
            print(f"running {job.law:12s} {column:14s} {jobdir}", flush=True)
            t0 = time.perf_counter()
            res = runner(jobdir, args.threads, args.reuse)
            rows.setdefault(job.law, {})[column] = {
                "status": res["status"],
                "failure_reason": res.get("failure_reason"),
                "wall_time": res.get("wall_time"),
                "n_steps": res.get("n_steps"),
                "steps_per_second": res.get("steps_per_second"),
                "max_punch_force": res.get("max_punch_force"),
                "porosity_final": res.get("porosity_final"),
                "eliminated_contacts_percent": res.get("eliminated_contacts_percent"),
                "jobdir": str(jobdir),
            }
            if res["status"] == "ok" and column in ("liggghts", "yade", "yade_plain"):
                try:
                    rows[job.law][column]["breakdown"] = (
                        liggghts_breakdown(jobdir) if sim == "liggghts" else yade_breakdown(jobdir)
                    )
                except (OSError, KeyError, ValueError) as err:
                    print(f"  (no timing breakdown: {err})")
            print(
                f"  -> {res['status']} {res.get('wall_time') or 0:.1f} s "
                f"(elapsed {time.perf_counter() - t0:.0f} s) {res.get('failure_reason') or ''}",
                flush=True,
            )

    columns = [v[0] for v in variants]
    print(f"\nsetup {setup_id} MP, seed 1, YADE threads {args.threads}; wall time [s]")
    print(f"{'law':12s} " + " ".join(f"{c:>14s}" for c in columns)
          + f" {'yade/liggghts':>14s} {'/ plain ratio':>14s}")  # fmt: skip
    plain_row = rows.get("none", {})
    plain_ratio = None
    if plain_row.get("yade_plain", {}).get("status") == "ok" and plain_row.get(
        "liggghts", {}
    ).get("status") == "ok":
        plain_ratio = plain_row["yade_plain"]["wall_time"] / plain_row["liggghts"]["wall_time"]
    for law, r in rows.items():

        def wall(x: dict[str, Any]) -> str:
            if not x:
                return "-"
            return f"{x['wall_time']:.1f}" if x["status"] == "ok" else "failed"

        lig, yade = r.get("liggghts", {}), r.get("yade", {})
        ratio = None
        if lig.get("status") == "ok" and yade.get("status") == "ok":
            ratio = yade["wall_time"] / lig["wall_time"]
        r["ratio_yade_liggghts"] = ratio
        rel = None if ratio is None or plain_ratio is None else ratio / plain_ratio
        r["ratio_over_plain_ratio"] = rel
        cells = " ".join(f"{wall(r.get(c, {})):>14s}" for c in columns)
        print(f"{law:12s} {cells} {'-' if ratio is None else f'{ratio:.2f}':>14s}"
              f" {'-' if rel is None else f'{rel:.2f}':>14s}")  # fmt: skip
    if plain_ratio is not None:
        worst = max((r["ratio_over_plain_ratio"] or 0.0) for r in rows.values())
        print(f"plain YADE / LIGGGHTS (law none) x{plain_ratio:.2f}; worst law's ratio over it "
              f"x{worst:.2f} (target <= x1.5: {'met' if worst <= 1.5 else 'NOT met'})")
    print_breakdown(rows)
    summary = {"setup": setup_id, "threads": args.threads, "columns": columns, "laws": rows}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    print(f"\nsummary: {args.out / 'summary.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
