"""Forces of one frozen state in YADE 2023.02a (the YADE side of ``cohesion-study frozen``).

Run by :mod:`comparison.diagnostics.frozen`::

    yade -n -x yade_scripts/frozen.py JOBDIR --state FILE --gap G --out DIR [--steps N]

What it does and writes: :mod:`comparison.yade.frozen`. Exit codes as compaction.py's.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(sys.argv[0]).resolve().parent))

import compaction  # noqa: F401  (closes YADE's servers, puts the package on sys.path)

if __name__ == "__main__":
    from comparison.yade import exits, frozen

    exits.run_script("frozen", frozen.main, sys.argv[1:])
    # exit here: falling back into yade's own start-up script after the frozen steps
    # ends in an AttributeError there (its `opts` is gone), i.e. exit status 1
    sys.exit(0)
