"""The YADE side of the study: the cohesion callback, LIGGGHTS mesh walls, loopback servers.

Modules used inside ``yade`` import only the standard library, numpy and
:mod:`comparison.laws` at module level (``yade`` inside functions); scipy is
optional. The design: ``docs/yade-cohesion.md``. This ``__init__`` imports nothing
(``yade -L comparison.yade.loopback`` imports it before YADE's libraries).
"""
