"""HTML pieces of the report: tables with units and verdict colours, figures, links."""

from __future__ import annotations

import html
import math

import pandas as pd

STYLE = """body{font-family:sans-serif;max-width:1200px;margin:2em auto;color:#222;
line-height:1.4}table{border-collapse:collapse;font-size:13px;margin:1em 0}td,th{border:1px
solid #ccc;padding:3px 6px;text-align:left;vertical-align:top}th{background:#eee}
.equivalent,.agree,.ok,.agrees{background:#d8f5d0}.different,.disagree,.failed,.outside,
.disagrees{background:#f8d4d4}.inconclusive,.missing,.not-testable{background:#fbf0c8}
img{max-width:100%;border:1px solid #ddd;margin:.5em 0}figcaption{font-size:13px;color:#444}
.note{font-size:13px;color:#444}dt{font-weight:bold}dd{margin:0 0 .5em 1.5em}"""

#: Columns whose cell text is also its CSS class (verdict colours).
_CLASSED = ("verdict", "status", "parity")


def escape(text: object) -> str:
    """HTML-escaped text."""
    return html.escape(str(text))


def _cell_class(column: str, text: str) -> str:
    word = text.split(":")[0].strip().replace(" ", "-")
    if column in _CLASSED or word in ("equivalent", "different", "inconclusive", "agree",
                                      "disagree", "not-testable"):
        return f' class="{escape(word)}"'
    return ""


def table(df: pd.DataFrame, formats: dict[str, str] | None = None) -> str:
    """``df`` as an HTML table; floats by ``formats`` (column -> format), NaN as "–"."""
    formats = formats or {}
    head = "".join(f"<th>{escape(c)}</th>" for c in df.columns)
    body = []
    for _, row in df.iterrows():
        cells = []
        for c in df.columns:
            v = row[c]
            if isinstance(v, float) and math.isnan(v):
                text = "–"
            elif isinstance(v, float) and c in formats:
                text = formats[c].format(v)
            else:
                text = str(v)
            cells.append(f"<td{_cell_class(str(c), text)}>{escape(text)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(body)}</table>"


def figure(name: str, caption: str) -> str:
    """An image beside the page with its caption."""
    return (f'<figure><img src="{escape(name)}" alt="{escape(caption)}"><figcaption>'
            f"{escape(caption)}</figcaption></figure>")


def paragraph(text: str, cls: str = "") -> str:
    """An escaped paragraph."""
    attr = f' class="{cls}"' if cls else ""
    return f"<p{attr}>{escape(text)}</p>"


def page(title: str, body: str) -> str:
    """The whole HTML document."""
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{escape(title)}"
            f"</title><style>{STYLE}</style></head><body>{body}</body></html>\n")
