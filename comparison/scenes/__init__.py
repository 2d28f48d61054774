"""Scenes beyond die compaction, set up once and run in both codes (the examples' twins)."""
