"""The HTML renderer of a report (:mod:`orchestrator.studies.report_doc`): one page.

The page is self-contained (the figures inline as ``data:`` URIs, the style inline, no
script, nothing fetched) and reads on a phone as on a desktop: the text reflows, the
figures scale to the width, a wide table scrolls inside its box instead of the page.

Examples
--------
>>> from orchestrator.studies.report_doc import Document, Heading, Table
>>> page = to_html(Document("R", (Heading("A b"), Table(("k",), (("1.5 s",),)))), ".")
>>> '<h2 id="a-b">A b</h2>' in page, '<td class="num">1.5 s</td>' in page
(True, True)
"""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

from orchestrator.studies.report_doc import (
    Block,
    Bullets,
    Document,
    Figure,
    Heading,
    Paragraph,
    Table,
)

__all__ = ["to_html", "STYLE"]

#: the page's style: system fonts, light and dark, a column of readable width, tables that
#: scroll in their box on a narrow screen
STYLE = """
:root { color-scheme: light dark; --fg: #1f2328; --bg: #ffffff; --muted: #59636e;
  --line: #d1d9e0; --head: #f6f8fa; --accent: #0969da; }
@media (prefers-color-scheme: dark) {
  :root { --fg: #e6edf3; --bg: #0d1117; --muted: #9198a1; --line: #3d444d;
    --head: #151b23; --accent: #4493f8; }
}
* { box-sizing: border-box; }
body { margin: 0; color: var(--fg); background: var(--bg);
  font: 16px/1.55 system-ui, -apple-system, "Segoe UI", Roboto, "Helvetica Neue", sans-serif; }
main { max-width: 72rem; margin: 0 auto; padding: 1rem 1.25rem 3rem; }
h1 { font-size: 1.65rem; line-height: 1.25; margin: .5rem 0 1rem; }
h2 { font-size: 1.3rem; line-height: 1.3; margin: 2.2rem 0 .8rem; padding-bottom: .3rem;
  border-bottom: 1px solid var(--line); }
h3 { font-size: 1.1rem; margin: 1.5rem 0 .5rem; }
p, li { overflow-wrap: break-word; max-width: 48rem; }
a { color: var(--accent); }
code { font: .88em/1.4 ui-monospace, SFMono-Regular, Menlo, Consolas, monospace;
  background: var(--head); padding: .05em .3em; border-radius: 4px; overflow-wrap: anywhere; }
nav { border: 1px solid var(--line); border-radius: 8px; padding: .5rem 1rem; margin: 1rem 0; }
nav ol { margin: .3rem 0; padding-left: 1.3rem; columns: 2 17rem; column-gap: 2rem; }
.table { overflow-x: auto; margin: 1rem 0; border: 1px solid var(--line); border-radius: 8px; }
table { border-collapse: collapse; min-width: 100%; font-size: .9rem;
  font-variant-numeric: tabular-nums; }
th, td { padding: .4rem .65rem; text-align: left; vertical-align: top;
  border-bottom: 1px solid var(--line); }
th { background: var(--head); font-weight: 600; }
tbody tr:last-child td { border-bottom: 0; }
td.num { text-align: right; white-space: nowrap; }
figure { margin: 1.2rem 0; }
img { display: block; max-width: 100%; height: auto; background: #fff; border-radius: 4px; }
figcaption { color: var(--muted); font-size: .9rem; margin-top: .3rem; }
.missing { color: var(--muted); font-style: italic; }
@media (max-width: 40rem) {
  body { font-size: 15px; }
  main { padding: .75rem .8rem 2rem; }
  h1 { font-size: 1.35rem; }
  th, td { padding: .3rem .45rem; }
}
"""

#: a cell that is a number, maybe with a unit or a percent sign (right-aligned)
_NUMBER = re.compile(r"^[-+]?(\d+(\.\d*)?|\.\d+)(e[-+]?\d+)?( ?(%|s|ms|Hz|pu|MVA|x))?$")


def _inline(text: str) -> str:
    """Escaped text with ```code``` spans as <code>."""
    parts = text.split("`")
    if len(parts) % 2 == 0:  # an unmatched backtick: plain text
        return html.escape(text)
    return "".join(
        f"<code>{html.escape(p)}</code>" if k % 2 else html.escape(p) for k, p in enumerate(parts)
    )


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "section"


def _cell(tag: str, text: str) -> str:
    cls = ' class="num"' if tag == "td" and (_NUMBER.match(text) or text == "-") else ""
    return f"<{tag}{cls}>{_inline(text)}</{tag}>"


def _table(t: Table) -> str:
    head = "".join(_cell("th", h) for h in t.header)
    body = "\n".join("<tr>" + "".join(_cell("td", c) for c in row) + "</tr>" for row in t.rows)
    return (
        f'<div class="table"><table>\n<thead><tr>{head}</tr></thead>\n'
        f"<tbody>\n{body}\n</tbody>\n</table></div>"
    )


def _figure(f: Figure, base: Path) -> str:
    path = base / f.path
    if not path.is_file():
        return (
            f'<p class="missing">{html.escape(f.caption)}: not written ({html.escape(f.path)})</p>'
        )
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    cap = html.escape(f.caption)
    return (
        f'<figure><img src="data:image/png;base64,{data}" alt="{cap}">'
        f"<figcaption>{cap} ({html.escape(f.path)})</figcaption></figure>"
    )


def _block(b: Block, base: Path, ids: dict[Heading, str]) -> str:
    if isinstance(b, Heading):
        tag = f"h{b.level}"
        anchor = f' id="{ids[b]}"' if b in ids else ""
        return f"<{tag}{anchor}>{_inline(b.text)}</{tag}>"
    if isinstance(b, Paragraph):
        return f"<p>{_inline(b.text)}</p>"
    if isinstance(b, Table):
        return _table(b)
    if isinstance(b, Figure):
        return _figure(b, base)
    if isinstance(b, Bullets):
        return "<ul>\n" + "\n".join(f"<li>{_inline(x)}</li>" for x in b.items) + "\n</ul>"
    raise TypeError(f"not a report block: {type(b).__name__}")


def to_html(doc: Document, base: str | Path) -> str:
    """The document as one HTML page, its figures read from ``base`` and inlined.

    Parameters
    ----------
    doc : Document
    base : path
        The folder the figures' paths are relative to (the report's folder).

    Returns
    -------
    str
        The page; a figure whose file is missing is named in its place.
    """
    base = Path(base)
    sections = [b for b in doc.blocks if isinstance(b, Heading) and b.level == 2]
    ids: dict[Heading, str] = {}
    for h in sections:
        slug = _slug(h.text)
        while slug in ids.values():
            slug += "-2"
        ids[h] = slug
    items = "".join(f'<li><a href="#{ids[h]}">{_inline(h.text)}</a></li>' for h in sections)
    nav = f'<nav aria-label="contents"><strong>Contents</strong><ol>{items}</ol></nav>'
    parts = []
    for b in doc.blocks:  # the contents after the opening paragraphs, before section 1
        if sections and b is sections[0]:
            parts.append(nav)
        parts.append(_block(b, base, ids))
    body = "\n".join(parts)
    title = html.escape(doc.title)
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{title}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<main>\n"
        f"<h1>{title}</h1>\n{body}\n</main>\n</body>\n</html>\n"
    )
