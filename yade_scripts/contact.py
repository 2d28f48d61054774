"""One two-body contact scenario in YADE: ``yade -n -x contact.py SCENARIO.json WORKDIR``.

Run by :mod:`comparison.yade_backend.contact`, which writes SCENARIO.json; the scene, its
recorder and its output: :mod:`comparison.yade.contact_scene`. Any error, or a
non-finite value, ends the run with a non-zero code.
"""

from __future__ import annotations

import sys

if __name__ == "__main__":  # yade runs scripts in its __main__
    from comparison.yade import contact_scene

    contact_scene.main(sys.argv)
