"""The YADE side of the study: the scenes, the cohesion callback, LIGGGHTS mesh walls.

Harness side (run by the study's Python, may import pandas and the rest of the
package): :mod:`~comparison.yade.compaction` (the compaction backend, as
:mod:`comparison.liggghts.compaction`) and :mod:`~comparison.yade.contact` (the
contact-scenario backend, as :mod:`comparison.liggghts.contact`).

Every other module is used inside ``yade`` (``yade_scripts/`` call them): the
compaction scene (:mod:`~comparison.yade.options`, :mod:`~comparison.yade.plan`,
:mod:`~comparison.yade.io`, :mod:`~comparison.yade.scene`,
:mod:`~comparison.yade.stages`, :mod:`~comparison.yade.frozen`), the contact scene
(:mod:`~comparison.yade.contact_scene`), the cohesion callback (callback, caps, pairs,
walls, mesh, model, bodies, engines, contacts, facets, batch), how a script ends
(:mod:`~comparison.yade.exits`, also read by the harness) and the loopback servers
(:mod:`~comparison.yade.loopback`). They import at module level only the standard
library, numpy and package modules that do the same (:mod:`comparison.laws`,
:mod:`~comparison.formats`, :mod:`~comparison.layout`, :mod:`~comparison.io`,
:mod:`~comparison.domain`, :mod:`comparison.inputs.schedule`,
:mod:`comparison.inputs.stepplan`, each other), ``yade`` inside functions; scipy and
numba (:mod:`~comparison.yade.wall_kernels`) are optional. The design:
``docs/yade-cohesion.md``. This ``__init__`` imports nothing (``yade -L
comparison.yade.loopback`` imports it before YADE's libraries).
"""
