"""A tiny document model rendered both to GitHub Markdown and to a self-contained HTML page.

Blocks are headings, paragraphs, tables and images; :func:`to_markdown` links images by relative
path, :func:`to_html` embeds them as base64 PNG so the page stands alone, or (``embed=False``,
``--no-embed``) links them by the same relative path, so the PNGs are stored once.
"""

from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Heading", "Paragraph", "Table", "Image", "Block", "to_markdown", "to_html"]


@dataclass(frozen=True)
class Heading:
    """Section heading; ``level`` 1-4; ``anchor`` an HTML id."""

    text: str
    level: int = 2
    anchor: str | None = None


@dataclass(frozen=True)
class Paragraph:
    """Plain text; ``code`` spans are written between backticks in the text."""

    text: str
    kind: str = "p"  # "p" | "note" | "list" (lines are items)


@dataclass(frozen=True)
class Table:
    """A table with a header row; ``caption`` above it."""

    header: list[str]
    rows: list[list[str]]
    caption: str | None = None
    align: list[str] = field(default_factory=list)  # "l" | "r" per column


@dataclass(frozen=True)
class Image:
    """A PNG figure, ``path`` relative to the document's folder."""

    path: str
    alt: str


Block = Heading | Paragraph | Table | Image


def _md_cell(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


def to_markdown(blocks: list[Block]) -> str:
    """GitHub-flavoured Markdown."""
    out: list[str] = []
    for b in blocks:
        if isinstance(b, Heading):
            if b.anchor:
                out.append(f'<a id="{b.anchor}"></a>\n')
            out.append(f"{'#' * b.level} {b.text}\n")
        elif isinstance(b, Paragraph):
            if b.kind == "list":
                out.append("\n".join(f"- {line}" for line in b.text.splitlines()) + "\n")
            elif b.kind == "note":
                out.append("> " + b.text.replace("\n", "\n> ") + "\n")
            else:
                out.append(b.text + "\n")
        elif isinstance(b, Table):
            if b.caption:
                out.append(f"**{b.caption}**\n")
            align = b.align or ["l"] * len(b.header)
            out.append("| " + " | ".join(_md_cell(h) for h in b.header) + " |")
            out.append("|" + "|".join("---:" if a == "r" else ":---" for a in align) + "|")
            for r in b.rows:
                out.append("| " + " | ".join(_md_cell(c) for c in r) + " |")
            out.append("")
        elif isinstance(b, Image):
            out.append(f"![{b.alt}]({b.path})\n")
    return "\n".join(out)


_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',Roboto,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;
color:#1b1b1b;line-height:1.45}
h1{font-size:1.7em;border-bottom:2px solid #444}h2{margin-top:2em;border-bottom:1px solid #bbb}h3{margin-top:1.5em}
table{border-collapse:collapse;margin:.6em 0 1.2em;font-size:.92em}
th,td{border:1px solid #ccc;padding:4px 8px;vertical-align:top}th{background:#eef1f5}
tr:nth-child(even) td{background:#fafafa}td.r{text-align:right;font-variant-numeric:tabular-nums}
caption{caption-side:top;text-align:left;font-weight:600;padding:4px 0}
img{max-width:100%;border:1px solid #ddd;margin:.5em 0}
blockquote{border-left:4px solid #c9a227;background:#fff9e6;margin:1em 0;padding:.5em 1em}
code{background:#f2f2f2;padding:0 3px;border-radius:3px}
"""


_LINK = re.compile(r"\[([^\]]+)\]\((#[A-Za-z0-9_\-]+|[A-Za-z0-9_./\-]+)\)")
_BOLD = re.compile(r"\*\*([^*]+)\*\*")


def _inline(text: str) -> str:
    """Escape, then render the Markdown we use inline: `code`, **bold** and [text](target) links."""
    parts = html.escape(text, quote=False).split("`")
    out = []
    for i, p in enumerate(parts):
        if i % 2:
            out.append(f"<code>{p}</code>")
        else:
            p = _BOLD.sub(r"<strong>\1</strong>", p)
            out.append(_LINK.sub(r"<a href='\2'>\1</a>", p))
    return "".join(out)


def to_html(blocks: list[Block], title: str, base: Path, embed: bool = True) -> str:
    """HTML of ``blocks``: self-contained (images read from ``base / image.path`` and embedded as base64
    PNG) or, with ``embed=False``, images linked by their relative path (the page needs its figures/ folder)."""
    out = ["<!DOCTYPE html>", "<html lang='en'><head><meta charset='utf-8'>",
           "<meta name='viewport' content='width=device-width, initial-scale=1'>",
           f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"]
    for b in blocks:
        if isinstance(b, Heading):
            anchor = f" id='{html.escape(b.anchor)}'" if b.anchor else ""
            out.append(f"<h{b.level}{anchor}>{_inline(b.text)}</h{b.level}>")
        elif isinstance(b, Paragraph):
            if b.kind == "list":
                out.append("<ul>" + "".join(f"<li>{_inline(line)}</li>" for line in b.text.splitlines()) + "</ul>")
            elif b.kind == "note":
                out.append(f"<blockquote>{_inline(b.text)}</blockquote>")
            else:
                out.append(f"<p>{_inline(b.text)}</p>")
        elif isinstance(b, Table):
            align = b.align or ["l"] * len(b.header)
            cap = f"<caption>{_inline(b.caption)}</caption>" if b.caption else ""
            head = "".join(f"<th>{_inline(h)}</th>" for h in b.header)
            body = "".join(
                "<tr>" + "".join(f"<td class='{a}'>{_inline(c)}</td>" for c, a in zip(r, align)) + "</tr>"
                for r in b.rows)
            out.append(f"<table>{cap}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
        elif isinstance(b, Image):
            if embed:
                src = "data:image/png;base64," + base64.b64encode((base / b.path).read_bytes()).decode("ascii")
            else:
                src = html.escape(Path(b.path).as_posix())
            out.append(f"<figure><img alt='{html.escape(b.alt)}' src='{src}'></figure>")
    out.append("</body></html>")
    return "\n".join(out)
