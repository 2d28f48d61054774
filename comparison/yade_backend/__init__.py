"""The YADE backend, harness side: what the study's Python does with YADE jobs.

:mod:`~comparison.yade_backend.compaction` (the compaction backend, as
:mod:`comparison.liggghts.compaction`) and :mod:`~comparison.yade_backend.contact` (the
contact-scenario backend, as :mod:`comparison.liggghts.contact`) write a job's inputs,
run ``yade`` on the scripts of ``yade_scripts/`` and read what they leave. They may
import pandas and the rest of the package. What runs inside ``yade`` is
:mod:`comparison.yade`.
"""
