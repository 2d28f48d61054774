"""Die-compaction geometry: matrix (die), lower punch and upper punch as triangle meshes.

The three tools are inscribed polygons of a chordal tolerance
(:mod:`comparison.polygon`) of the set-up's circles
(:mod:`~comparison.inputs.geometry.die`), built as :mod:`trimesh` meshes
(:mod:`~comparison.inputs.geometry.meshes`) and written as ASCII STL files that both
YADE's ``ymport.stl`` and LIGGGHTS's ``fix mesh/surface`` read
(:mod:`~comparison.inputs.geometry.stl`). All lengths are in metres (SI), also inside the
STL files. The names below are the package's face.
"""

from comparison.inputs.geometry.die import (
    DieGeometry,
    cavity_volume,
    cross_section_area,
    die_segments,
    punch_segments,
)
from comparison.inputs.geometry.meshes import (
    LIGGGHTS_DEFAULT_CURVATURE_DEG,
    LIGGGHTS_SOFT_MIN_ANGLE_DEG,
    MESH_NAMES,
    die_meshes,
    facet_counts,
    min_angle_degrees,
    platen_meshes,
)
from comparison.inputs.geometry.stl import stl_text, write_die_stls, write_stl
from comparison.polygon import polygon_area, sagitta, segments_for_tolerance

__all__ = [
    "LIGGGHTS_DEFAULT_CURVATURE_DEG",
    "LIGGGHTS_SOFT_MIN_ANGLE_DEG",
    "MESH_NAMES",
    "DieGeometry",
    "cavity_volume",
    "cross_section_area",
    "die_meshes",
    "die_segments",
    "facet_counts",
    "min_angle_degrees",
    "platen_meshes",
    "polygon_area",
    "punch_segments",
    "sagitta",
    "segments_for_tolerance",
    "stl_text",
    "write_die_stls",
    "write_stl",
]
