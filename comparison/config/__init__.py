"""The study file: its schema (keys, types, defaults, units), loading and validation, located
input errors.
"""
