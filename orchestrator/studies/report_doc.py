"""A report as data (headings, paragraphs, tables, figures, lists) and its Markdown renderer.

``mgcosim reproduce`` builds one :class:`Document` (``reproduce_report.build_report``) and
renders it twice: :func:`to_markdown` gives ``report.md``, ``report_html.to_html`` gives
``report.html``; every number is formatted once, in the document.  Text may hold
```code``` spans (backticks), which both renderers keep as code.

Examples
--------
>>> doc = Document("R", (Heading("A"), Paragraph("x `y`"), Table(("k", "v"), (("a", "1"),))))
>>> print(to_markdown(doc))
# R
<BLANKLINE>
## A
<BLANKLINE>
x `y`
<BLANKLINE>
| k | v |
| --- | --- |
| a | 1 |
<BLANKLINE>
"""

from __future__ import annotations

from dataclasses import dataclass

from orchestrator.cosim.files import markdown_table

__all__ = ["Heading", "Paragraph", "Table", "Figure", "Bullets", "Document", "to_markdown"]


@dataclass(frozen=True)
class Heading:
    """A section heading (level 2) or a sub-heading (level 3)."""

    text: str
    level: int = 2


@dataclass(frozen=True)
class Paragraph:
    """One paragraph of text."""

    text: str


@dataclass(frozen=True)
class Table:
    """A table: the header and the rows, every cell already text."""

    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


@dataclass(frozen=True)
class Figure:
    """A PNG figure by its path relative to the report's folder."""

    path: str
    caption: str


@dataclass(frozen=True)
class Bullets:
    """A list of short items."""

    items: tuple[str, ...]


Block = Heading | Paragraph | Table | Figure | Bullets


@dataclass(frozen=True)
class Document:
    """A report: its title and its blocks in reading order."""

    title: str
    blocks: tuple[Block, ...]


def _block_markdown(b: Block) -> str:
    if isinstance(b, Heading):
        return "#" * b.level + " " + b.text
    if isinstance(b, Paragraph):
        return b.text
    if isinstance(b, Table):
        return markdown_table(b.header, b.rows)
    if isinstance(b, Figure):
        return f"![{b.caption}]({b.path})"
    if isinstance(b, Bullets):
        return "\n".join(f"- {x}" for x in b.items)
    raise TypeError(f"not a report block: {type(b).__name__}")


def to_markdown(doc: Document) -> str:
    """The document as Markdown (GitHub tables), blocks separated by blank lines."""
    parts = [f"# {doc.title}", *(_block_markdown(b) for b in doc.blocks)]
    return "\n\n".join(parts) + "\n"
