"""One die-compaction job in YADE 2023.02a, from a prepared job directory.

Run directly (what :mod:`comparison.yade_backend.compaction` does)::

    yade -n -x yade_scripts/compaction.py JOBDIR [--mode full|settle|from_settled]
         [--initial-state FILE] [--vtk] [--surfaces mesh|stl] [--verlet-radii X]

or as one line of a ``yade-batch`` table (:mod:`comparison.campaigns.batch`; the
options: :mod:`comparison.yade.options`). The scene is :mod:`comparison.yade.scene`,
its stage loop and raw output :mod:`comparison.yade.stages`.

Exit codes (:mod:`comparison.yade.exits`): 0 ok; 3 non-finite state (NaN); 2 bad
input; 1 any other error.

YADE 2023.02a starts a Python prompt server (port 9000+) and an XML-RPC info server
(21000+) before running a script, both bound to *all* interfaces although they print
"localhost" (and the prompt's "non-127.0.0.* rejected" check does not stop the login).
The first thing this script does is close them; importing it (``frozen.py``) does the
same and puts the package on ``sys.path``.
"""

from __future__ import annotations

import gc
import socketserver
import sys
from pathlib import Path


def _close_remote_servers() -> list[str]:
    """Shut down the servers yade.remote.runServers() bound to 0.0.0.0."""
    closed = []
    for obj in gc.get_objects():
        if isinstance(obj, socketserver.BaseServer):
            try:
                addr = obj.server_address
                obj.shutdown()
                obj.server_close()
                closed.append(f"{type(obj).__name__}{tuple(addr)}")
            except Exception as err:  # keep running: this is hardening, not physics
                print(f"[compaction] could not close {obj!r}: {err}", flush=True)
    return closed


CLOSED_SERVERS = _close_remote_servers()

# the package (comparison.laws, comparison.yade) lives next to yade_scripts/
_REPO = Path(sys.argv[0]).resolve().parent.parent if sys.argv and sys.argv[0] else None
if _REPO is not None and (_REPO / "comparison").is_dir() and str(_REPO) not in sys.path:
    sys.path.insert(0, str(_REPO))

if __name__ == "__main__":  # yade runs scripts in its __main__; importing does not run
    from comparison.yade import exits, stages

    exits.run_script("compaction", lambda argv: stages.main(argv, CLOSED_SERVERS), sys.argv[1:])
