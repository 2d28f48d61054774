"""The cross-simulator report of a campaign directory.

``write_report(DIR)`` collects the job table (:mod:`comparison.campaigns.aggregate`) and
writes ``DIR/report/index.html`` with its PNG figures and CSV tables beside it: one
self-contained folder that opens from disk. What the page says is built in
:mod:`comparison.report.document`, its order in :mod:`comparison.report.page`; the
statistics in :mod:`comparison.report.stats` (TOST), the job-by-job parity in
:mod:`comparison.report.parity`, the paper's findings in
:mod:`comparison.report.findings`, the figures' conventions in
:mod:`comparison.report.figures`. The names below are the package's face.
"""

from comparison.report.data import REPORT_DIR
from comparison.report.document import Report, build, render_html, write_report

__all__ = ["REPORT_DIR", "Report", "build", "render_html", "write_report"]
