"""What the command modules share: the STUDY argument, the job filters, tables."""

from __future__ import annotations

import argparse
from typing import Any

from comparison.config.errors import InputError
from comparison.simulators import JOB_TIMEOUT

#: Everything worked.
EXIT_OK = 0
#: A job or a simulation failed, or ``reproduce``/``--check`` found a mismatch.
EXIT_FAILED = 1
#: Bad input: a study or scenario file, an option, a path, a tampered job directory.
EXIT_INPUT = 2
#: Every job ran, but a result is flagged unstable (``results.json`` ``"stable": false``).
EXIT_UNSTABLE = 3
#: The disk (or a quota) is full: ``run`` names the job and the path it could not write,
#: records the job as not run and says how much space the jobs left need.
EXIT_NO_SPACE = 4
#: Interrupted (Ctrl-C).
EXIT_INTERRUPTED = 130
#: stdout was closed early (``cohesion-study plan --json | head``): 128 + SIGPIPE.
EXIT_BROKEN_PIPE = 141


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows every option's default; ``(default: None)`` and flags' False are left out."""

    def _get_help_string(self, action: argparse.Action) -> str:
        help_text = action.help or ""
        if action.default in (None, False, argparse.SUPPRESS) or "%(default)" in help_text \
                or not action.option_strings:
            return help_text
        return help_text + " (default: %(default)s)"


#: Default of every --timeout: a job's wall-time limit (simulators.JOB_TIMEOUT).
DEFAULT_TIMEOUT: float = JOB_TIMEOUT
#: Help of every STUDY positional.
STUDY_HELP = "study YAML file (keys: docs/study-file.md), e.g. configs/demo.yaml"
#: Filter options: (option, Job attribute, type, what it selects).
FILTERS = (("setup", int, "setup id"), ("psd", str, "PSD name"), ("law", str, "cohesion law"),
           ("simulator", str, "simulator"), ("seed", int, "seed"))


def add_filters(p: argparse.ArgumentParser) -> None:
    """Add the repeatable --setup/--psd/--law/--simulator/--seed options."""
    for name, kind, what in FILTERS:
        p.add_argument(f"--{name}", type=kind, action="append", metavar=name.upper(),
                       help=f"only this {what} (repeatable; default: every {what} of the study)")


def check_filters(study: Any, args: argparse.Namespace) -> None:
    """Every filter value must exist in the study; InputError naming the allowed ones."""
    allowed = {"setup": [s.id for s in study.setups], "psd": list(study.psds),
               "law": list(study.laws), "simulator": list(study.simulators),
               "seed": list(study.seeds)}
    for name, _kind, _what in FILTERS:
        for value in getattr(args, name, None) or []:
            if value not in allowed[name]:
                raise InputError(
                    f"{name} {value!r} is not in the study; allowed: "
                    + ", ".join(str(v) for v in allowed[name]),
                    file=str(args.study), fix=f"pick --{name} from that list")


def load_jobs(args: argparse.Namespace) -> tuple[Any, list[Any]]:
    """The study and its jobs selected by the filter options.

    Commands that write (``--out``) pack every bed first, so a study whose
    particles do not fit fails before anything is written. A filter value the
    study does not have is an InputError naming the allowed values.
    """
    from comparison.config.study import load_study
    from comparison.jobs import check_packings, expand, select

    study = load_study(args.study)
    check_filters(study, args)
    if getattr(args, "out", None) is not None:
        check_packings(study)
    jobs = select(expand(study), setup=args.setup, psd=args.psd, law=args.law,
                  simulator=args.simulator, seed=args.seed)
    if not jobs:
        raise InputError("the filters select no job", file=str(args.study),
                         fix="check --setup/--psd/--law/--simulator/--seed against the study")
    return study, jobs


def print_table(header: list[str], table: list[list[str]]) -> None:
    """Columns padded to their widest cell, two spaces apart (``plan``'s format)."""
    widths = [max(len(h), *(len(t[i]) for t in table)) for i, h in enumerate(header)]
    print("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)))
    for t in table:
        print("  ".join(c.ljust(w) for c, w in zip(t, widths, strict=True)))


