"""Deck primitives shared by the LIGGGHTS 3.8.0 decks (compaction, contact) and jinja2.

Exact number formatting, templates and writing the rendered files
(:mod:`~comparison.liggghts.deck.text`); the contact model of a law and the material
lines (:mod:`~comparison.liggghts.deck.model`); ``read_data`` files
(:mod:`~comparison.liggghts.deck.bodies`). Square walls come from
:mod:`comparison.inputs.geometry.planes`; what a run leaves (logs, thermo output, dumps)
is read by :mod:`comparison.liggghts.io`. The names below are the package's face.
"""

from comparison.liggghts.deck.bodies import Atom, Box, data_file
from comparison.liggghts.deck.model import (
    GranularModel,
    granular_model,
    hardness_lines,
    material_lines,
    pair_matrix,
)
from comparison.liggghts.deck.text import fmt, fmt_seq, render_template, write_files

__all__ = [
    "Atom",
    "Box",
    "GranularModel",
    "data_file",
    "fmt",
    "fmt_seq",
    "granular_model",
    "hardness_lines",
    "material_lines",
    "pair_matrix",
    "render_template",
    "write_files",
]
