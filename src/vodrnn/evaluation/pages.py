"""A report as a list of blocks, rendered once as Markdown and once as HTML.

The report's content is built once (:mod:`vodrnn.evaluation.report`); this module only
renders it, so ``report.md`` and ``index.html`` cannot drift apart.  Every link and image
source is a path relative to the report folder.
"""

from __future__ import annotations

import html
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Cell:
    """A table cell; ``kind`` ("better", "worse", "paper", "mean", "text") styles it in HTML."""

    text: str
    kind: str = ""


@dataclass(frozen=True)
class Heading:
    text: str
    level: int = 2


@dataclass(frozen=True)
class Paragraph:
    """Text, then optional links (label, relative href) after it; ``kind="warning"`` stands out."""

    text: str
    links: tuple[tuple[str, str], ...] = ()
    kind: str = ""


@dataclass(frozen=True)
class Table:
    header: tuple[str, ...]
    rows: tuple[tuple[Cell, ...], ...]
    caption: str = ""


@dataclass(frozen=True)
class Figures:
    """Images shown in the page (alt, src), then links to more (label, href)."""

    images: tuple[tuple[str, str], ...]
    links: tuple[tuple[str, str], ...] = field(default=())


Block = Heading | Paragraph | Table | Figures

_STYLE = (
    "body{font-family:sans-serif;max-width:1250px;margin:2em auto;padding:0 1em;color:#222}"
    "table{border-collapse:collapse;margin:.6em 0 1.2em}td,th{border:1px solid #ccc;padding:3px 7px;"
    "text-align:right;white-space:nowrap}th{background:#f3f3f3;font-weight:600;white-space:normal}"
    "td:first-child,th:first-child,td.text,th.text{text-align:left}td.text{white-space:normal}"
    "caption{caption-side:bottom;text-align:left;font-size:.85em;color:#555;padding-top:.3em}"
    ".better{background:#d9f2d9}.worse{background:#f8d7d7}.paper{color:#555;background:#f6f6fb}"
    ".mean{font-weight:600;border-top:2px solid #888}"
    ".figs{display:flex;flex-wrap:wrap;gap:8px;align-items:flex-start}"
    ".figs img{height:auto}.figs img.wide{max-width:min(100%,700px)}.figs img.square{max-width:min(100%,500px)}"
    ".scroll{overflow-x:auto;max-width:100%}"
    "p{line-height:1.4}p.warning{background:#fff5d6;border-left:4px solid #e0a800;padding:.4em .7em}"
)


def _md_links(links: tuple[tuple[str, str], ...]) -> str:
    return " ".join(f"[{label}]({href})" for label, href in links)


def _md_cell(cell: Cell) -> str:
    """A cell in Markdown, which has no colours: a mean row's cell in bold, a worse one marked."""
    if cell.kind == "mean" and cell.text:
        return f"**{cell.text}**"
    return f"{cell.text} (worse)" if cell.kind == "worse" else cell.text


def to_markdown(title: str, blocks: list[Block]) -> str:
    """GitHub-flavoured Markdown."""
    lines = [f"# {title}", ""]
    for b in blocks:
        if isinstance(b, Heading):
            lines += [f"{'#' * b.level} {b.text}", ""]
        elif isinstance(b, Paragraph):
            text = f"**Note:** {b.text}" if b.kind == "warning" else b.text
            lines += [" ".join(t for t in (text, _md_links(b.links)) if t), ""]
        elif isinstance(b, Table):
            lines += ["| " + " | ".join(b.header) + " |", "|" + " --- |" * len(b.header)]
            lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in b.rows]
            lines += ([""] + [f"*{b.caption}*"] if b.caption else []) + [""]
        else:
            lines += [f"![{alt}]({src})" for alt, src in b.images]
            lines += ([""] + [_md_links(b.links)] if b.links else []) + [""]
    return "\n".join(lines).rstrip() + "\n"


def to_html(title: str, blocks: list[Block]) -> str:
    """One self-contained HTML page (inline style, images by relative path)."""
    e = html.escape

    def links(items: tuple[tuple[str, str], ...]) -> str:
        return " ".join(f"<a href='{e(href)}'>{e(label)}</a>" for label, href in items)

    def image(alt: str, src: str) -> str:
        shape = "square" if "trajectory" in src else "wide"
        return f"<a href='{e(src)}'><img class='{shape}' src='{e(src)}' alt='{e(alt)}'></a>"

    out = [f"<h1>{e(title)}</h1>"]
    for b in blocks:
        if isinstance(b, Heading):
            out.append(f"<h{b.level}>{e(b.text)}</h{b.level}>")
        elif isinstance(b, Paragraph):
            cls = f" class='{b.kind}'" if b.kind else ""
            out.append(f"<p{cls}>{e(b.text)} {links(b.links)}</p>")
        elif isinstance(b, Table):
            text = [bool(b.rows) and all(row[i].kind == "text" for row in b.rows) for i in range(len(b.header))]
            head = "".join(f"<th class='text'>{e(h)}</th>" if t else f"<th>{e(h)}</th>" for h, t in zip(b.header, text))
            body = "".join("<tr>" + "".join(f"<td class='{c.kind}'>{e(c.text)}</td>" if c.kind else
                                            f"<td>{e(c.text)}</td>" for c in row) + "</tr>" for row in b.rows)
            caption = f"<caption>{e(b.caption)}</caption>" if b.caption else ""
            # a wide table scrolls in its own box, not the whole page (narrow windows, phones)
            out.append(f"<div class='scroll'><table>{caption}<thead><tr>{head}</tr></thead>"
                       f"<tbody>{body}</tbody></table></div>")
        else:
            out.append("<div class='figs'>" + "".join(image(alt, src) for alt, src in b.images) + "</div>")
            if b.links:
                out.append(f"<p>{links(b.links)}</p>")
    return (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
            f"<meta name='viewport' content='width=device-width, initial-scale=1'><title>{e(title)}</title>"
            f"<style>{_STYLE}</style></head><body>{''.join(out)}</body></html>\n")
