"""LIGGGHTS 3.8.0: die-compaction and contact-scenario backends, one package.

A setup followed through a run stays here:

* :mod:`comparison.liggghts.plan` — the run's :class:`~comparison.liggghts.plan.Plan`:
  the job's step plan (:mod:`comparison.inputs.stepplan`, ``setup.json``'s
  ``derived.step_plan``, the steps YADE executes too) for one mode and settled step;
* :mod:`comparison.liggghts.deck` — deck primitives shared by both decks: exact number
  formatting, templates, the contact model of a law (:class:`GranularModel`),
  material lines, ``read_data`` files, square wall meshes;
* :mod:`comparison.liggghts.render` — the die-compaction deck (``in.compaction``,
  ``templates/compaction.in.j2``) and its data file, from a plan and a contact model;
* :mod:`comparison.liggghts.io` — what the run reads and writes: the prepared
  particles and settled states, the log, thermo output and dumps, the raw CSVs;
* :mod:`comparison.liggghts.compaction` — the backend (:func:`run`, the contract
  :class:`comparison.backends.Backend`): plan once, render, run, parse, check settling;
* :mod:`comparison.liggghts.contact` — the contact-scenario backend
  (``simulate``, :mod:`comparison.contact.runner`).

The deck (atom types, meshes, stages, settling until rest, timing and the
thermo rows kept): ``docs/liggghts-deck.md``.
"""
