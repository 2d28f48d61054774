"""Two-body contact scenarios in YADE:
``yade -n -x contact.py SCENARIO.json WORKDIR [SCENARIO.json WORKDIR ...]``.

Run by :mod:`comparison.yade_backend.contact`, which writes each SCENARIO.json; the scene,
its recorder and its output: :mod:`comparison.yade.contact_scene`. One scenario: any
error, or a non-finite value, ends the run with a non-zero code. Several: they run in
turn in this one process, each logging in its WORKDIR, a failed one recorded there and
the rest run (:func:`comparison.yade.contact_scene.run_batch`).
"""

from __future__ import annotations

import sys

if __name__ == "__main__":  # yade runs scripts in its __main__
    from comparison.yade import contact_scene

    contact_scene.main(sys.argv)
