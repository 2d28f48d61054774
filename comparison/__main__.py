"""``python -m comparison`` is the ``cohesion-study`` command."""

from comparison.cli import main

raise SystemExit(main())
