"""Building HTML safely: every string is escaped unless it is :class:`Html` already, so a
task prompt or a failure reason can never inject markup. A page is one file with its style
inline; images go in as ``data:`` URIs, videos are referenced by relative paths."""

from __future__ import annotations

import base64
import html
from collections.abc import Collection, Iterable, Mapping, Sequence
from pathlib import Path

__all__ = ["Html", "data_uri", "el", "escape", "join", "link", "page", "table"]


class Html(str):
    """Markup that is already safe: inserted as it is."""


def escape(value: object) -> Html:
    """``value`` as text (``Html`` as it is; ``None`` as nothing)."""
    if isinstance(value, Html):
        return value
    if value is None:
        return Html("")
    return Html(html.escape(str(value), quote=True))


def join(children: Iterable[object]) -> Html:
    """Children in order: ``Html`` as it is, iterables flattened, anything else escaped."""
    parts: list[str] = []
    for child in children:
        if isinstance(child, (str, bytes)) or not isinstance(child, Iterable):
            parts.append(escape(child))
        else:
            parts.append(join(child))
    return Html("".join(parts))


_VOID = frozenset({"br", "hr", "img", "meta", "source", "link"})


def el(tag: str, *children: object, **attrs: object) -> Html:
    """``<tag attrs>children</tag>``. Attribute names: a trailing ``_`` is dropped (``class_``),
    ``_`` becomes ``-``; ``True`` writes the bare name, ``None`` and ``False`` leave it out."""
    rendered = []
    for name, value in attrs.items():
        if value is None or value is False:
            continue
        key = name.rstrip("_").replace("_", "-")
        rendered.append(f" {key}" if value is True else f' {key}="{escape(value)}"')
    opening = f"<{tag}{''.join(rendered)}>"
    if tag in _VOID:
        return Html(opening)
    return Html(f"{opening}{join(children)}</{tag}>")


def link(href: str, text: object) -> Html:
    return el("a", text, href=href)


def table(header: Sequence[object], rows: Iterable[Sequence[object]], *, numeric: Collection[int] = ()) -> Html:
    """A table with one header row; the columns numbered in ``numeric`` are right-aligned."""
    head = el("tr", [el("th", h, class_="num" if i in numeric else None) for i, h in enumerate(header)])
    body = [el("tr", [el("td", c, class_="num" if i in numeric else None) for i, c in enumerate(row)]) for row in rows]
    return el("table", el("thead", head), el("tbody", body))


_MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".svg": "image/svg+xml"}


def data_uri(data: bytes | Path, mime: str | None = None) -> str:
    """A ``data:`` URI of ``data`` (bytes, or a file whose suffix names the type)."""
    if isinstance(data, Path):
        mime = mime or _MIME.get(data.suffix.lower(), "application/octet-stream")
        data = data.read_bytes()
    return f"data:{mime or 'application/octet-stream'};base64,{base64.b64encode(data).decode('ascii')}"


_STYLE = """
body{font:15px/1.45 system-ui,-apple-system,"Segoe UI",sans-serif;color:#222;margin:0 auto;max-width:1200px;padding:1rem 1.5rem}
h1{font-size:1.5rem;margin:.4rem 0}h2{font-size:1.2rem;margin-top:2rem;border-bottom:1px solid #ddd;padding-bottom:.2rem}
h3{font-size:1rem;margin:1rem 0 .3rem}
table{border-collapse:collapse;margin:.5rem 0}th,td{padding:.2rem .6rem;border-bottom:1px solid #eee;text-align:left;vertical-align:top}
th{background:#f6f6f6}.num{text-align:right;font-variant-numeric:tabular-nums}
img{max-width:100%;height:auto}video{width:100%;height:auto;background:#000}
.meta{color:#666}.ok{color:#0a7d32;font-weight:600}.bad{color:#b3261e;font-weight:600}
.grid{display:grid;grid-template-columns:repeat(auto-fill,minmax(300px,1fr));gap:1rem}
.card{border:1px solid #e3e3e3;border-radius:6px;padding:.5rem}.card p{margin:.3rem 0}
.small{font-size:.85rem}nav{margin:.3rem 0 1rem}nav a{margin-right:.8rem}code{background:#f3f3f3;padding:0 .2rem;border-radius:3px}
"""


def page(title: str, *body: object, meta: Mapping[str, str] | None = None) -> str:
    """A complete HTML document titled ``title`` with ``body``."""
    metas = [el("meta", name=k, content=v) for k, v in (meta or {}).items()]
    head = el("head", el("meta", charset="utf-8"), el("meta", name="viewport", content="width=device-width, initial-scale=1"),
              metas, el("title", title), el("style", Html(_STYLE)))
    return "<!DOCTYPE html>\n" + el("html", head, el("body", *body), lang="en") + "\n"
