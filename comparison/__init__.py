"""Comparative DEM studies of cohesive powders in YADE and LIGGGHTS.

This package must stay importable from YADE's interpreter (Debian's
``/usr/bin/python3`` with numpy 1.24): modules used inside ``yade`` import only
the standard library and numpy, and this ``__init__`` imports nothing heavy.
"""

__version__ = "0.1.0"
