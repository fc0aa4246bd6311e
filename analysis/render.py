"""The report as documents: one outline of blocks, written out as Markdown or as HTML.

Every number shown is read from the JSON-safe ``stats`` mapping that is also written to
``stats.json`` (missing values are ``None`` there and shown as an en dash), so the documents
cannot show a number the JSON does not hold. The HTML is one self-contained file: figures are
embedded as base64 SVG, the CSS is inline and there is no script or network resource.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

MISSING = "–"


@dataclass(frozen=True)
class Heading:
    level: int
    text: str


@dataclass(frozen=True)
class Paragraph:
    text: str


@dataclass(frozen=True)
class Bullets:
    items: tuple[str, ...]


@dataclass(frozen=True)
class Table:
    caption: str
    headers: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


@dataclass(frozen=True)
class SideBySide:
    tables: tuple[Table, ...]


@dataclass(frozen=True)
class FigureRef:
    name: str
    caption: str


Block = Heading | Paragraph | Bullets | Table | SideBySide | FigureRef


@dataclass(frozen=True, kw_only=True)
class FigureAsset:
    """A figure as the documents embed it: PNG file name (Markdown), SVG bytes (HTML)."""

    png_name: str
    svg: bytes


# ---------------------------------------------------------------------------- formatting


def number(value: Any, digits: int = 3) -> str:
    """``digits`` significant digits, en dash for a missing value."""
    if value is None:
        return MISSING
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    return f"{value:.{digits}g}"


def fixed(value: Any, decimals: int = 2) -> str:
    if value is None:
        return MISSING
    rounded = round(value, decimals)
    # -1e-17 (float noise on an exactly 0 criterion) must not print as "-0.00".
    return f"{rounded + 0.0 if rounded != 0 else 0.0:.{decimals}f}"


def percent(fraction: Any, decimals: int = 1) -> str:
    return MISSING if fraction is None else f"{100 * fraction:.{decimals}f}"


def p_value(value: Any) -> str:
    if value is None:
        return MISSING
    return "< 0.0001" if value < 1e-4 else f"{value:.4f}"


def p_clause(value: Any) -> str:
    """ "p = 0.0123" or "p < 0.0001" inside a sentence."""
    text = p_value(value)
    return f"p {text}" if text.startswith("<") else f"p = {text}"


def interval(low: Any, high: Any, formatter=number) -> str:
    if low is None or high is None:
        return MISSING
    return f"[{formatter(low)}, {formatter(high)}]"


# ------------------------------------------------------------------------------ outline


def outline(stats: Mapping[str, Any]) -> list[Block]:
    """The report's blocks, in reading order."""
    blocks: list[Block] = [Heading(1, stats["title"])]
    blocks += _summary(stats)
    blocks += _table1(stats)
    blocks.append(
        FigureRef(
            "figure13",
            "Figure 13 (as in the paper): success rate per condition. Whiskers: minimum and "
            "maximum; box: interquartile range; bar: median; points: participants (jittered "
            "sideways).",
        )
    )
    blocks += _participants(stats)
    blocks += _inference(stats)
    blocks += _sdt(stats)
    blocks += _gee(stats)
    blocks += _psychometric(stats)
    blocks += _provenance(stats)
    if stats["notes"]:
        blocks += [Heading(2, "Notes"), Bullets(tuple(stats["notes"]))]
    return blocks


def _summary(stats: Mapping[str, Any]) -> list[Block]:
    data = stats["data"]
    catch = [c["name"] for c in data["conditions"] if c["catch"]]
    text = (
        f"Protocol {', '.join(stats['protocol']['names']) or 'unknown (trials.csv only)'}; "
        f"seed {', '.join(str(s) for s in stats['protocol']['seeds']) or MISSING}. "
        f"{data['n_analysed']} trials analysed from {data['n_participants']} participant(s) in "
        f"{len(stats['provenance'])} source(s), conditions "
        f"{', '.join(c['name'] for c in data['conditions'])}. Success is 'yes' on a stimulus "
        f"trial and 'no' on a catch trial (catch: {', '.join(catch) or 'none'}; from "
        f"{'; '.join(data['catch_sources'])})."
    )
    dropped = (
        f"Excluded: {data['n_practice_excluded']} practice trial(s), "
        f"{data['n_missing_id_dropped']} trial(s) without participant or condition, "
        f"{data['n_unreadable_response_dropped']} trial(s) with an unreadable or missing "
        f"response, out of {data['n_rows']} rows read."
    )
    return [Paragraph(text), Paragraph(dropped)]


_TABLE1_ROWS = (
    ("n_participants", "Participants"),
    ("median_pct", "Median success (%)"),
    ("std_pct", "Std (%, ddof = 1)"),
    ("mean_pct", "Mean (%)"),
    ("q1_pct", "Q1 (%)"),
    ("q3_pct", "Q3 (%)"),
    ("min_pct", "Min (%)"),
    ("max_pct", "Max (%)"),
)


def _table1(stats: Mapping[str, Any]) -> list[Block]:
    rows = stats["table1"]
    measured = Table(
        "Table 1 (as in the paper): success rate across participants per condition",
        ("",) + tuple(r["condition"] for r in rows),
        tuple(
            (label,)
            + tuple(number(r[key]) if key == "n_participants" else fixed(r[key]) for r in rows)
            for key, label in _TABLE1_ROWS
        ),
    )
    blocks: list[Block] = [Heading(2, "Table 1: success rate per condition")]
    reference = stats["reference"]
    if reference is None:
        blocks.append(measured)
        return blocks
    conditions = tuple(reference["table"])
    keys = [k for k, _ in _TABLE1_ROWS if any(k in v for v in reference["table"].values())]
    ref_table = Table(
        f"Reference: {reference['source'] or reference['path']}",
        ("",) + conditions,
        tuple(
            (label,) + tuple(fixed(reference["table"][c].get(key)) for c in conditions)
            for key, label in _TABLE1_ROWS
            if key in keys
        ),
    )
    comparison = Table(
        "Measured vs reference",
        ("Condition", "Statistic", "Measured", "Reference", "Difference"),
        tuple(
            (
                r["condition"],
                r["statistic"],
                fixed(r["measured"]),
                fixed(r["reference"]),
                fixed(r["difference"]),
            )
            for r in reference["comparison"]
        ),
    )
    blocks += [SideBySide((measured, ref_table)), comparison]
    return blocks


def _participants(stats: Mapping[str, Any]) -> list[Block]:
    return [
        Heading(2, "Success per participant and condition"),
        Table(
            "Success rate with its Wilson 95 % interval",
            (
                "Participant",
                "Condition",
                "Trials",
                "Successes",
                "'yes'",
                "Success (%)",
                "Wilson 95 % CI (%)",
            ),
            tuple(
                (
                    r["participant"],
                    r["condition"],
                    number(r["trials"]),
                    number(r["successes"]),
                    number(r["n_yes"]),
                    percent(r["success_rate"]),
                    interval(r["wilson_low"], r["wilson_high"], percent),
                )
                for r in stats["per_participant"]
            ),
        ),
    ]


def _inference(stats: Mapping[str, Any]) -> list[Block]:
    omnibus = stats["omnibus"]
    blocks: list[Block] = [Heading(2, "Within-subject inference")]
    if omnibus["method"] is None:
        blocks.append(Paragraph(f"Omnibus test not computed: {omnibus['reason']}."))
    else:
        blocks.append(
            Paragraph(
                f"Omnibus test used: {omnibus['method']} ({omnibus['reason']}). "
                f"Statistic {number(omnibus['statistic'], 4)}, df {number(omnibus['df'])}, "
                f"{p_clause(omnibus['p_value'])}, over {omnibus['n_blocks']} blocks; "
                f"effect size {omnibus['effect_size_name']} = {number(omnibus['effect_size'])}."
            )
        )
    pairs = stats["pairwise"]
    if pairs:
        blocks.append(
            Paragraph(
                f"Pairwise tests, Holm-corrected within each family; primary test: "
                f"{pairs[0]['primary_test']}. Difference = a - b of participants' success rates "
                f"(percentage points, t 95 % CI); r = matched-pairs rank-biserial correlation "
                f"(percentile bootstrap 95 % CI over participants)."
            )
        )
        blocks.append(
            Table(
                "Pairwise comparisons",
                (
                    "a",
                    "b",
                    "n",
                    "Difference (pp)",
                    "95 % CI",
                    "Wilcoxon p",
                    "Holm",
                    "r",
                    "r 95 % CI",
                    "McNemar a-only / b-only",
                    "McNemar p",
                    "Holm",
                ),
                tuple(
                    (
                        r["condition_a"],
                        r["condition_b"],
                        number(r["n_participants"]),
                        percent(r["mean_difference"]),
                        interval(
                            r["mean_difference_ci_low"], r["mean_difference_ci_high"], percent
                        ),
                        f"{p_value(r['wilcoxon_p'])} ({r['wilcoxon_method']})",
                        p_value(r["wilcoxon_p_holm"]),
                        fixed(r["rank_biserial"]),
                        interval(r["rank_biserial_ci_low"], r["rank_biserial_ci_high"], fixed),
                        f"{r['mcnemar_a_only']} / {r['mcnemar_b_only']}"
                        if r["mcnemar_p"] is not None
                        else MISSING,
                        p_value(r["mcnemar_p"]),
                        p_value(r["mcnemar_p_holm"]),
                    )
                    for r in pairs
                ),
            )
        )
    return blocks


def _sdt(stats: Mapping[str, Any]) -> list[Block]:
    sdt = stats["sdt"]
    blocks: list[Block] = [Heading(2, "Signal detection: d' and criterion c")]
    if not sdt["per_participant"]:
        blocks.append(Paragraph(f"Not computed: {sdt['reason']}."))
        return blocks
    blocks.append(Paragraph(sdt["reason"] + "."))
    blocks.append(
        Table(
            "Across participants (t 95 % CI)",
            ("Condition", "n", "Mean d'", "95 % CI", "Median d'", "Mean c", "95 % CI"),
            tuple(
                (
                    r["condition"],
                    number(r["n_participants"]),
                    fixed(r["mean_d_prime"]),
                    interval(r["d_prime_ci_low"], r["d_prime_ci_high"], fixed),
                    fixed(r["median_d_prime"]),
                    fixed(r["mean_criterion"]),
                    interval(r["criterion_ci_low"], r["criterion_ci_high"], fixed),
                )
                for r in sdt["summary"]
            ),
        )
    )
    blocks.append(
        Table(
            "Per participant (hit and false-alarm rates after the log-linear correction)",
            ("Participant", "Condition", "Hits", "False alarms", "H", "F", "d'", "c"),
            tuple(
                (
                    r["participant"],
                    r["condition"],
                    f"{r['hits']}/{r['n_signal']}",
                    f"{r['false_alarms']}/{r['n_noise']}",
                    fixed(r["hit_rate"], 3),
                    fixed(r["false_alarm_rate"], 3),
                    fixed(r["d_prime"]),
                    fixed(r["criterion"]),
                )
                for r in sdt["per_participant"]
            ),
        )
    )
    return blocks


def _gee(stats: Mapping[str, Any]) -> list[Block]:
    gee = stats["gee"]
    blocks: list[Block] = [Heading(2, "GEE logistic model")]
    model = (
        f"{gee['formula']}, Binomial family (logit link), exchangeable working correlation "
        f"within participant, robust standard errors; {gee['n_observations']} trials in "
        f"{gee['n_clusters']} clusters."
    )
    if not gee["computed"]:
        blocks.append(Paragraph(f"{model} Not computed: {gee['reason']}."))
        return blocks
    blocks.append(
        Paragraph(
            f"{model} Working correlation {number(gee['working_correlation'])}. Odds ratios of "
            f"'yes' against {gee['reference']}; the intercept row is {gee['reference']}'s odds."
        )
    )
    blocks.append(
        Table(
            "Odds ratios (95 % CI)",
            ("Term", "Odds ratio", "95 % CI", "p", "log-odds", "SE"),
            tuple(
                (
                    t["term"],
                    number(t["odds_ratio"]),
                    interval(t["ci_low"], t["ci_high"]),
                    p_value(t["p_value"]),
                    fixed(t["coefficient"], 3),
                    fixed(t["std_error"], 3),
                )
                for t in gee["terms"]
            ),
        )
    )
    if gee["fit_warnings"]:
        blocks.append(Bullets(tuple(f"Fit warning: {w}" for w in gee["fit_warnings"])))
    return blocks


def _psychometric(stats: Mapping[str, Any]) -> list[Block]:
    psychometric = stats["psychometric"]
    if psychometric is None:
        return []
    settings = stats["analysis"]
    blocks: list[Block] = [
        Heading(2, "Psychometric functions"),
        Paragraph(
            f"Maximum-likelihood fit of psi(x) = guess + (1 - guess - lapse) F(x), F "
            f"{psychometric['sigmoid']}, guess fitted in [0, 0.5], lapse in [0, 0.1]. Threshold: "
            f"level at the midpoint of psi; width: distance between F = 0.05 and 0.95. Intervals: "
            f"parametric bootstrap, {settings['bootstrap']} refits, percentile "
            f"{100 * settings['confidence']:.0f} %."
        ),
        Table(
            "Fits per participant and pooled",
            (
                "Who",
                "Condition",
                "Parameter",
                "Trials",
                "Threshold",
                "95 % CI",
                "Width",
                "95 % CI",
                "Guess",
                "Lapse",
                "log L",
            ),
            tuple(
                (
                    r["participant"],
                    r["condition"],
                    r["stimulus_parameter"],
                    number(r["n_trials"]),
                    number(r["threshold"], 4),
                    interval(r["threshold_ci_low"], r["threshold_ci_high"]),
                    number(r["width"]),
                    interval(r["width_ci_low"], r["width_ci_high"]),
                    fixed(r["guess"], 3),
                    fixed(r["lapse"], 3),
                    fixed(r["log_likelihood"], 2),
                )
                for r in psychometric["fits"]
            ),
        ),
        FigureRef(
            "psychometric",
            "P(yes) against the stimulus level: pooled data (area proportional to trials), "
            "participants' fits (grey), pooled fit and its threshold interval (red).",
        ),
    ]
    if psychometric["notes"]:
        blocks.append(Bullets(tuple(psychometric["notes"])))
    return blocks


def _provenance(stats: Mapping[str, Any]) -> list[Block]:
    blocks: list[Block] = [Heading(2, "Provenance")]
    for source in stats["provenance"]:
        session = source["session"] or {}
        items = [
            f"directory: {source['directory']}",
            f"trials.csv: {source['trials_csv']} (sha256 {source['trials_sha256']})",
            f"protocol.yaml: {source['protocol_yaml'] or MISSING}"
            + (f" (sha256 {source['protocol_sha256']})" if source["protocol_sha256"] else ""),
            f"protocol: {source['protocol_name'] or MISSING}; seed: {number(source['seed'])}",
            f"rows read {source['n_rows']}, practice {source['n_practice']}, without id "
            f"{source['n_missing_id']}, unreadable response {source['n_unreadable_response']}, "
            f"analysed {source['n_analysed']}",
        ]
        items += [f"session.json {key}: {_inline(value)}" for key, value in session.items()]
        blocks += [Heading(3, f"Source {source['index'] + 1}"), Bullets(tuple(items))]
    software = stats["software"]
    settings = stats["analysis"]
    blocks.append(Heading(3, "Software and settings"))
    blocks.append(
        Bullets(
            tuple(f"{name}: {version}" for name, version in software.items())
            + tuple(f"analysis {name}: {_inline(value)}" for name, value in settings.items())
        )
    )
    return blocks


def _inline(value: Any) -> str:
    if isinstance(value, Mapping):
        return ", ".join(f"{k} {_inline(v)}" for k, v in value.items()) or MISSING
    if isinstance(value, list):
        return ", ".join(_inline(v) for v in value) or MISSING
    return MISSING if value is None else str(value)


# ----------------------------------------------------------------------------- Markdown


def to_markdown(blocks: Sequence[Block], figures: Mapping[str, FigureAsset]) -> str:
    """GitHub-flavoured Markdown; figures link the PNG files next to the document."""
    out: list[str] = []
    for block in blocks:
        if isinstance(block, Heading):
            out.append(f"{'#' * block.level} {_md(block.text)}")
        elif isinstance(block, Paragraph):
            out.append(_md(block.text))
        elif isinstance(block, Bullets):
            out.append("\n".join(f"- {_md(item)}" for item in block.items))
        elif isinstance(block, Table):
            out.append(_md_table(block))
        elif isinstance(block, SideBySide):
            out.extend(_md_table(table) for table in block.tables)
        elif isinstance(block, FigureRef) and block.name in figures:
            out.append(
                f"![{_md(block.caption)}]({figures[block.name].png_name})\n\n*{_md(block.caption)}*"
            )
    return "\n\n".join(out) + "\n"


def _md(text: str) -> str:
    # Characters Markdown would read as markup in participant ids, conditions or paths.
    for char in "\\`*_[]<>|":
        text = text.replace(char, "\\" + char)
    return text


def _md_table(table: Table) -> str:
    lines = [f"**{_md(table.caption)}**", ""]
    lines.append("| " + " | ".join(_md(h) for h in table.headers) + " |")
    lines.append("|" + "|".join("---" for _ in table.headers) + "|")
    lines += ["| " + " | ".join(_md(cell) for cell in row) + " |" for row in table.rows]
    return "\n".join(lines)


# --------------------------------------------------------------------------------- HTML

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; max-width: 64rem;
  margin: 2rem auto; padding: 0 1rem; color: #222; line-height: 1.4; }
h1 { font-size: 1.6rem; } h2 { font-size: 1.25rem; margin-top: 2rem;
  border-bottom: 1px solid #ccc; } h3 { font-size: 1.05rem; }
table { border-collapse: collapse; margin: 0.5rem 0 1rem; font-size: 0.85rem; }
caption { text-align: left; font-weight: 600; padding-bottom: 0.25rem; }
th, td { border: 1px solid #ccc; padding: 0.2rem 0.5rem; text-align: right; }
th:first-child, td:first-child { text-align: left; }
thead th { background: #f2f2f2; }
.side-by-side { display: flex; gap: 2rem; flex-wrap: wrap; align-items: flex-start; }
figure { margin: 1rem 0; } figure img { max-width: 100%; height: auto; }
figcaption { font-size: 0.85rem; color: #444; }
ul { font-size: 0.85rem; } li { overflow-wrap: anywhere; }
@media print {
  body { max-width: none; margin: 0; font-size: 10pt; }
  h2 { break-after: avoid; } table, figure { break-inside: avoid; }
  thead th { background: none; }
}
@page { size: A4; margin: 15mm; }
"""


def to_html(blocks: Sequence[Block], figures: Mapping[str, FigureAsset], title: str) -> str:
    """One self-contained HTML5 file."""
    body: list[str] = []
    for block in blocks:
        if isinstance(block, Heading):
            body.append(f"<h{block.level}>{html.escape(block.text)}</h{block.level}>")
        elif isinstance(block, Paragraph):
            body.append(f"<p>{html.escape(block.text)}</p>")
        elif isinstance(block, Bullets):
            items = "".join(f"<li>{html.escape(item)}</li>" for item in block.items)
            body.append(f"<ul>{items}</ul>")
        elif isinstance(block, Table):
            body.append(_html_table(block))
        elif isinstance(block, SideBySide):
            tables = "".join(_html_table(table) for table in block.tables)
            body.append(f'<div class="side-by-side">{tables}</div>')
        elif isinstance(block, FigureRef) and block.name in figures:
            data = base64.b64encode(figures[block.name].svg).decode("ascii")
            caption = html.escape(block.caption)
            body.append(
                f'<figure><img src="data:image/svg+xml;base64,{data}" alt="{caption}">'
                f"<figcaption>{caption}</figcaption></figure>"
            )
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{html.escape(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n"
        + "\n".join(body)
        + "\n</body>\n</html>\n"
    )


def _html_table(table: Table) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in table.headers)
    rows = "".join(
        "<tr>" + "".join(f"<td>{html.escape(cell)}</td>" for cell in row) + "</tr>"
        for row in table.rows
    )
    return (
        f"<table><caption>{html.escape(table.caption)}</caption>"
        f"<thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>"
    )
