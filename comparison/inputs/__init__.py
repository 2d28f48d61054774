"""What a setup derives before any simulator runs: particle lists, packings, die and punch
meshes, the punch schedule and settling, the step plan.
"""
