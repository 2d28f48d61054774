"""Subcommands of ``cohesion-study``; each module registers its own parser."""
