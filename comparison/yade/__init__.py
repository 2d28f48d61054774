"""What runs inside ``yade``: the scenes, the cohesion callback, LIGGGHTS mesh walls.

The harness side of YADE (the compaction and contact-scenario backends, which may import
pandas) is :mod:`comparison.yade_backend`.

Every module here is used inside ``yade`` (``yade_scripts/`` call them): the
compaction scene (:mod:`~comparison.yade.options`, :mod:`~comparison.yade.plan`,
:mod:`~comparison.yade.io`, :mod:`~comparison.yade.scene`,
:mod:`~comparison.yade.stages`, :mod:`~comparison.yade.frozen`), the contact scene
(:mod:`~comparison.yade.contact_scene`), the cohesion callback (callback, kernel, pairs,
walls, wall_kernels, mesh, model, bodies, engines, facets, sliding), how a script ends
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
