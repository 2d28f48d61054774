"""Two-body contact scenarios run in YADE and LIGGGHTS, for checking laws contact by contact."""
