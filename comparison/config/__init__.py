"""The study file: located YAML (located), schema fields and their checks (fields), conversion
to frozen dataclasses and back (schema), the study's sections (sections), the whole study and
its checks across sections (study), graded input errors (errors).
"""
