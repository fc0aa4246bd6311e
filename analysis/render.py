"""The report's documents from the templates in ``analysis/templates/`` (jinja2).

The content is :func:`analysis.sections.outline`; this module only chooses the markup. HTML is
autoescaped (a participant id or a path cannot inject markup); the Markdown template escapes
every value with the ``md`` filter. The HTML page is one self-contained file: the CSS is
inline, figures are embedded as base64 SVG, and there is no script or network resource, so it
works from any directory, by e-mail or printed.
"""

from __future__ import annotations

import base64
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache

import jinja2

from analysis.sections import Outline


@dataclass(frozen=True, kw_only=True)
class FigureAsset:
    """A figure as the documents show it: the PNG's file name (Markdown), SVG bytes (HTML)."""

    png_name: str
    svg: bytes

    @property
    def html_src(self) -> str:
        return "data:image/svg+xml;base64," + base64.b64encode(self.svg).decode("ascii")


def markdown_escape(text: object) -> str:
    """Characters Markdown would read as markup in participant ids, conditions or paths."""
    text = str(text)
    for char in "\\`*_[]<>|":
        text = text.replace(char, "\\" + char)
    return text


@cache
def environment() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("analysis", "templates"),
        autoescape=lambda name: not (name or "").endswith(".md.j2"),
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        undefined=jinja2.StrictUndefined,  # a misspelt field is an error, not an empty cell
    )
    env.filters["md"] = markdown_escape
    return env


def to_html(outline: Outline, figures: Mapping[str, FigureAsset]) -> str:
    return environment().get_template("report.html.j2").render(outline=outline, figures=figures)


def to_markdown(outline: Outline, figures: Mapping[str, FigureAsset]) -> str:
    text = environment().get_template("report.md.j2").render(outline=outline, figures=figures)
    return "\n".join(line.rstrip() for line in text.splitlines()).strip() + "\n"
