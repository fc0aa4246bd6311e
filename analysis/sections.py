"""The report's content as data: sections of paragraphs, tables, figures and definition lists.

Every text and number shown is read from the JSON-safe ``stats`` mapping that is also written
to ``stats.json`` (missing values are ``None`` there and shown as an en dash), so the documents
cannot show a number the JSON does not hold. The markup is the templates' job
(``analysis/templates/``): the HTML page and the Markdown file render this one outline.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

from analysis.formats import (
    MISSING,
    fixed,
    interval,
    number,
    p_clause,
    p_value,
    percent,
    rank_biserial_interval,
)
from analysis.psychometric import identification_note
from analysis.text import cut


@dataclass(frozen=True)
class Paragraph:
    kind: ClassVar[str] = "paragraph"
    text: str


@dataclass(frozen=True)
class Bullets:
    kind: ClassVar[str] = "bullets"
    items: tuple[str, ...]


@dataclass(frozen=True)
class Subheading:
    kind: ClassVar[str] = "subheading"
    text: str


@dataclass(frozen=True)
class Table:
    kind: ClassVar[str] = "table"
    caption: str
    headers: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


@dataclass(frozen=True)
class SideBySide:
    kind: ClassVar[str] = "side_by_side"
    tables: tuple[Table, ...]


@dataclass(frozen=True)
class Figure:
    kind: ClassVar[str] = "figure"
    name: str  # a key of the figures mapping; a figure that was not drawn is left out
    caption: str


@dataclass(frozen=True)
class Definitions:
    """A definition list: (term, description) pairs."""

    kind: ClassVar[str] = "definitions"
    items: tuple[tuple[str, str], ...]


Block = Paragraph | Bullets | Subheading | Table | SideBySide | Figure | Definitions


@dataclass(frozen=True)
class Section:
    id: str  # the HTML anchor of the table of contents
    title: str
    blocks: tuple[Block, ...]


@dataclass(frozen=True)
class Outline:
    title: str
    sections: tuple[Section, ...]


def outline(stats: Mapping[str, Any]) -> Outline:
    """The report's sections, in reading order (those that do not apply are left out)."""
    adaptive_only = stats.get("design") == "adaptive"
    sections = [Section("summary", "Summary", tuple(_summary(stats)))]
    if stats.get("adaptive"):
        sections.append(Section("adaptive", "Adaptive procedures", tuple(_adaptive(stats))))
    if not adaptive_only:
        sections.append(Section("table1", "Table 1: success rate per condition", _table1(stats)))
    sections.append(
        Section("participants", "Success per participant and condition", _participants(stats))
    )
    if not adaptive_only:
        sections += [
            Section("inference", "Within-subject inference", _inference(stats)),
            Section("sdt", "Signal detection: d' and criterion c", _sdt(stats)),
            Section("gee", "GEE logistic model", _gee(stats)),
        ]
    if stats["psychometric"] is not None:
        sections.append(Section("psychometric", "Psychometric functions", _psychometric(stats)))
    sections.append(Section("provenance", "Provenance", _provenance(stats)))
    if stats["notes"]:
        sections.append(Section("notes", "Notes", (Bullets(tuple(stats["notes"])),)))
    return Outline(stats["title"], tuple(sections))


def _summary(stats: Mapping[str, Any]) -> list[Block]:
    data = stats["data"]
    catch = [c["name"] for c in data["conditions"] if c["catch"]]
    dropped = data["n_missing_id_dropped"] + data["n_unreadable_response_dropped"]
    invalid = sum(int(s.get("n_invalid") or 0) for s in stats.get("provenance") or [])
    counts = (
        f"{data['n_rows']} trials recorded, {data['n_practice_excluded']} practice, "
        + (f"{invalid} invalid presses, " if invalid else "")
        + (f"{dropped} dropped (unreadable), " if dropped else "")
        + f"{data['n_analysed']} analysed"
    )
    text = (
        f"Protocol {', '.join(stats['protocol']['names']) or 'unknown (trials.csv only)'}; "
        f"seed {', '.join(str(s) for s in stats['protocol']['seeds']) or MISSING}. "
        f"{counts}, from {data['n_participants']} participant(s) in "
        f"{len(stats['provenance'])} source(s); conditions "
        f"{', '.join(c['name'] for c in data['conditions'])}. Success is 'yes' on a stimulus "
        f"trial and 'no' on a catch trial (catch: {', '.join(catch) or 'none'}; from "
        f"{'; '.join(data['catch_sources'])})."
    )
    blocks: list[Block] = [Paragraph(text)]
    blocks += [Paragraph(t) for t in _design_sentences(stats)]
    if dropped:
        blocks.append(
            Paragraph(
                f"Dropped: {data['n_missing_id_dropped']} trial(s) without participant or "
                f"condition, {data['n_unreadable_response_dropped']} with an unreadable or "
                f"missing response."
            )
        )
    if stats.get("design") == "adaptive":
        blocks.append(
            Paragraph(
                "Every stimulus trial's level was chosen by an adaptive procedure, so a success "
                "rate per condition reflects the procedure's target, not the condition: Table 1, "
                "Figure 13 and the between-condition tests (omnibus, pairwise, d', GEE) are not "
                "computed. The thresholds are in 'Adaptive procedures'."
            )
        )
    return blocks


def _design_sentences(stats: Mapping[str, Any]) -> list[str]:
    """What the sources' protocols say of their design beyond conditions and repetitions:
    the 2IFC task, blocks and their counterbalancing, catch placement, invalid presses and
    their repeats, confidence ratings (one sentence each, from every source)."""
    sources = stats.get("provenance") or []
    designs = [s.get("design") or {} for s in sources]
    out: list[str] = []
    tasks = {d.get("task", "yes_no") for d in designs}
    if "2ifc" in tasks:
        references = sorted({str(d.get("reference")) for d in designs if d.get("task") == "2ifc"})
        out.append(
            f"Two-interval forced choice{' in some sources' if len(tasks) > 1 else ''}: each "
            f"trial presents its condition in one of two presses and the reference "
            f"({', '.join(references)}) in the other; success is naming the stimulus interval "
            f"(chance 50 %), there are no catch trials, and psychometric fits fix the guess "
            f"rate at 0.5."
        )
    for d in designs:
        blocks = d.get("blocks")
        how = d.get("counterbalance")
        if blocks or how:
            listed = (
                "; ".join(f"{cut(b)}: {', '.join(map(str, c))}" for b, c in blocks.items())
                if isinstance(blocks, Mapping)
                else "each condition its own block"
            )
            order = (
                "counterbalanced across participants by a Williams design (a Latin square "
                "balanced for first-order carry-over; each participant's row is trials.csv's "
                "counterbalance_row)"
                if how
                else f"in {d.get('block_order', 'random')} order"
            )
            out.append(f"Blocks ({listed}), {order}.")
            break
    for d in designs:
        catch = d.get("catch")
        if isinstance(catch, Mapping):
            out.append(
                f"Catch trials ({cut(catch.get('condition'))}) placed at random: "
                f"{100 * float(catch.get('rate', 0)):g} % of the trials, at least "
                f"{catch.get('min_gap')} other trial(s) before each."
            )
            break
    n_invalid = sum(int(s.get("n_invalid") or 0) for s in sources)
    n_repeats = sum(int(s.get("n_repeats") or 0) for s in sources)
    repeating = any(d.get("repeat_invalid") for d in designs)
    if n_invalid or repeating:
        rules = sorted({f for d in designs for f in (d.get("invalid_if") or ["no_f1"])})
        out.append(
            f"Invalid presses ({' or '.join(rules)}): {n_invalid}, recorded and not analysed"
            + (f"; {n_repeats} trial(s) were presented again" if repeating else "")
            + "."
        )
    scales = sorted({str(d["confidence"]) for d in designs if d.get("confidence")})
    if scales:
        out.append(f"Confidence ratings after each answer, on {', '.join(scales)} "
                   f"(trials.csv's confidence).")
    return out


# ----------------------------------------------------------------------------- adaptive


def _adaptive(stats: Mapping[str, Any]) -> list[Block]:
    adaptive = stats["adaptive"]
    blocks: list[Block] = [Paragraph(adaptive["description"])]
    sessions = {t["session"] for p in adaptive["procedures"] for t in p["tracks"]}
    sessions |= {r["session"] for r in adaptive["catch"]}
    several = len(sessions) > 1  # the session column only tells pooled sessions apart

    def who(row: Mapping[str, Any]) -> tuple[str, ...]:
        return (row["participant"], row["session"]) if several else (row["participant"],)

    lead = ("Participant", "Session") if several else ("Participant",)
    for procedure in adaptive["procedures"]:
        name, method = procedure["name"], procedure["method"]
        blocks.append(Subheading(name if name == method else f"{name} ({method})"))
        blocks.append(Paragraph(procedure["description"]))
        blocks.append(
            Figure(
                procedure["figure"],
                f"{procedure['name']}: the level of each trial against the procedure's trial "
                f"number, one panel per participant (filled: 'yes', open: 'no'"
                + ("; rings: reversals" if procedure["method"] == "staircase" else "")
                + "); dashed line and band: the threshold estimate and its 95 % interval.",
            )
        )
        headers = lead + ("Trials", "Stopped by")
        if procedure["method"] == "staircase":
            headers += ("Reversals", "Used", "Threshold", "95 % CI", "sd")
        else:
            headers += ("Posterior mean", "95 % interval", "Posterior sd")
        rows = []
        for track in procedure["tracks"]:
            row = who(track) + (
                number(track["n_trials"]),
                track["stopped_by"],
            )
            if procedure["method"] == "staircase":
                row += (
                    number(track["n_reversals"]),
                    number(track["n_used"]),
                    number(track["threshold"], 4),
                    interval(track["ci_low"], track["ci_high"], lambda v: number(v, 4)),
                    number(track["sd"], 3),
                )
            else:
                row += (
                    number(track["threshold"], 4),
                    interval(track["ci_low"], track["ci_high"], lambda v: number(v, 4)),
                    number(track["sd"], 3),
                )
            rows.append(row)
        blocks.append(
            Table(
                f"{procedure['name']}: threshold per participant ({procedure['parameter']})",
                headers,
                tuple(rows),
            )
        )
        summary = procedure["summary"]
        if summary["n"]:
            blocks.append(
                Paragraph(
                    f"Across {summary['n']} participant(s): mean threshold "
                    f"{number(summary['mean'], 4)} {procedure['parameter']}, t 95 % CI "
                    f"{interval(summary['ci_low'], summary['ci_high'], lambda v: number(v, 4))}."
                )
            )
    catch = adaptive["catch"]
    if catch:
        blocks.append(Subheading("Catch trials"))
        blocks.append(
            Table(
                "False alarms ('yes' on a catch trial) per participant",
                lead
                + (
                    "Catch trials",
                    "False alarms",
                    "Rate (%)",
                    "Wilson 95 % CI (%)",
                ),
                tuple(
                    who(r)
                    + (
                        number(r["n_catch"]),
                        number(r["n_false_alarms"]),
                        percent(r["rate"]),
                        interval(r["wilson_low"], r["wilson_high"], percent),
                    )
                    for r in catch
                ),
            )
        )
    return blocks


# ----------------------------------------------------------------------- constant stimuli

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


def _table1(stats: Mapping[str, Any]) -> tuple[Block, ...]:
    rows = stats["table1"]
    measured = Table(
        "Measured: success rate across participants per condition",
        ("",) + tuple(r["condition"] for r in rows),
        tuple(
            (label,)
            + tuple(number(r[key]) if key == "n_participants" else fixed(r[key]) for r in rows)
            for key, label in _TABLE1_ROWS
        ),
    )
    figure = Figure(
        "figure13",
        "Figure 13 (as in the paper): success rate per condition. Whiskers: minimum and "
        "maximum; box: interquartile range; bar: median; points: participants (jittered "
        "sideways)"
        + (
            f"; diamonds: the reference medians ({stats['reference']['source'] or 'reference'})."
            if (stats.get("figure13") or {}).get("reference_medians_pct")
            else "."
        ),
    )
    reference = stats["reference"]
    if reference is None:
        return (measured, figure)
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
    return (SideBySide((measured, ref_table)), figure, comparison)


def _participants(stats: Mapping[str, Any]) -> tuple[Block, ...]:
    return (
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
    )


def _inference(stats: Mapping[str, Any]) -> tuple[Block, ...]:
    omnibus = stats["omnibus"]
    blocks: list[Block] = []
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
                f"Pairwise tests, Holm-corrected within each family (Wilcoxon; McNemar); "
                f"primary test: {pairs[0]['primary_test']}. Difference = a - b of participants' "
                f"success rates (percentage points, t 95 % CI); effect r = matched-pairs "
                f"rank-biserial correlation (percentile bootstrap 95 % CI over participants)."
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
                    "Difference 95 % CI",
                    "Wilcoxon p",
                    "Wilcoxon p (Holm)",
                    "effect r",
                    "r 95 % CI",
                    "McNemar a-only / b-only",
                    "McNemar p",
                    "McNemar p (Holm)",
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
                        rank_biserial_interval(
                            r["rank_biserial_ci_low"], r["rank_biserial_ci_high"]
                        ),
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
    return tuple(blocks)


def _sdt(stats: Mapping[str, Any]) -> tuple[Block, ...]:
    sdt = stats["sdt"]
    if not sdt["per_participant"]:
        return (Paragraph(f"Not computed: {sdt['reason']}."),)
    return (
        Paragraph(sdt["reason"] + "."),
        Table(
            "Across participants (t 95 % CI)",
            ("Condition", "n", "Mean d'", "d' 95 % CI", "Median d'", "Mean c", "c 95 % CI"),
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
        ),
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
        ),
    )


def _gee(stats: Mapping[str, Any]) -> tuple[Block, ...]:
    gee = stats["gee"]
    model = (
        f"{gee['formula']}, Binomial family (logit link), exchangeable working correlation "
        f"within participant, robust standard errors; {gee['n_observations']} trials in "
        f"{gee['n_clusters']} clusters."
    )
    if not gee["computed"]:
        return (Paragraph(f"{model} Not computed: {gee['reason']}."),)
    blocks: list[Block] = [
        Paragraph(
            f"{model} Working correlation {number(gee['working_correlation'])}. Odds ratios of "
            f"'yes' against {gee['reference']}; the intercept row is {gee['reference']}'s odds."
        ),
        Table(
            "Odds ratios (95 % CI)",
            ("Term", "Odds ratio", "OR 95 % CI", "p", "log-odds", "SE"),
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
        ),
    ]
    if gee["fit_warnings"]:
        blocks.append(Bullets(tuple(f"Fit warning: {w}" for w in gee["fit_warnings"])))
    return tuple(blocks)


def _psychometric(stats: Mapping[str, Any]) -> tuple[Block, ...]:
    psychometric = stats["psychometric"]
    settings = stats["analysis"]
    fits = psychometric["fits"]
    blocks: list[Block] = [
        Paragraph(
            f"Maximum-likelihood fit of psi(x) = guess + (1 - guess - lapse) F(x), F "
            f"{psychometric['sigmoid']}, guess fitted in [0, 0.5], lapse in [0, 0.1]. Threshold: "
            f"level at the midpoint of psi; width: distance between F = 0.05 and 0.95. Intervals "
            f"({100 * settings['confidence']:.0f} %): parametric bootstrap, "
            f"{settings['bootstrap']} refits, percentile; for a fit whose width the data do not "
            f"identify, the profile-likelihood interval instead (see the notes below the table). "
            f"Positive parameters (amplitudes, forces, durations) are fitted on a log scale, so "
            f"their intervals stay above zero."
        ),
        Table(
            "Fits per participant and pooled",
            (
                "Who",
                "Condition",
                "Parameter",
                "Scale",
                "Trials",
                "Threshold",
                "Threshold 95 % CI",
                "Width",
                "Width 95 % CI",
                "Guess",
                "Lapse",
                "log L",
            ),
            tuple(
                (
                    r["participant"],
                    r["condition"],
                    str(r.get("parameter_label") or r["stimulus_parameter"]),
                    str(r.get("scale") or MISSING),
                    number(r["n_trials"]),
                    number(r["threshold"], 4),
                    interval(r["threshold_ci_low"], r["threshold_ci_high"]),
                    number(r["width"]),
                    interval(r["width_ci_low"], r["width_ci_high"]),
                    fixed(r["guess"], 3),
                    fixed(r["lapse"], 3),
                    fixed(r["log_likelihood"], 2),
                )
                for r in fits
            ),
        ),
        Figure(
            "psychometric",
            "P(yes) against the stimulus level: pooled data (area proportional to trials), "
            "participants' fits (grey), pooled fit and its threshold interval (red).",
        ),
    ]
    notes = [
        f"{r['participant']}, {r['condition']}: {note}"
        for r in fits
        if (note := identification_note(r))
    ]
    notes += list(psychometric["notes"])
    if notes:
        blocks.append(Bullets(tuple(notes)))
    return tuple(blocks)


# ---------------------------------------------------------------------------- provenance


def _provenance(stats: Mapping[str, Any]) -> tuple[Block, ...]:
    blocks: list[Block] = []
    sessions = [s["session"] or {} for s in stats["provenance"]]
    for source, session in zip(stats["provenance"], sessions, strict=True):
        blocks.append(Subheading(f"Source {source['index'] + 1}: {source['directory']}"))
        items = [
            ("trials.csv", f"{source['trials_csv']} (sha256 {source['trials_sha256']})"),
            (
                "Trials",
                f"{source['n_rows']} recorded, {source['n_practice']} practice, "
                f"{source['n_missing_id']} without id, {source['n_unreadable_response']} "
                f"unreadable, {source['n_analysed']} analysed",
            ),
            ("Protocol", source["protocol_name"] or MISSING),
            (
                "protocol.yaml",
                f"{source['protocol_yaml']} (sha256 {source['protocol_sha256']})"
                if source["protocol_yaml"]
                else MISSING,
            ),
            ("Seed", number(source["seed"])),
        ]
        if session:
            items += [
                ("Session", str(session.get("session", MISSING))),
                ("Status", str(session.get("status", MISSING))),
                (
                    "Recorded (UTC)",
                    f"{session.get('started_utc') or MISSING} to "
                    f"{session.get('ended_utc') or MISSING}",
                ),
                ("Responder", str(session.get("responder") or MISSING)),
                ("Device", str(session.get("device") or MISSING)),
                (
                    "Participants",
                    ", ".join(map(str, session.get("participant_ids") or [])) or MISSING,
                ),
            ]
            recorded_sha = session.get("protocol_sha256")
            if (
                recorded_sha
                and source["protocol_sha256"]
                and recorded_sha != source["protocol_sha256"]
            ):
                items.append(
                    (
                        "Protocol hash mismatch",
                        f"session.json records protocol sha256 {recorded_sha}: protocol.yaml "
                        f"changed after the session ran",
                    )
                )
            # What session.json does not say is left out rather than listed as a dash.
            items = [(term, text) for term, text in items if text != MISSING]
            if session.get("resumed_utc"):
                items.append(("Resumed (UTC)", ", ".join(map(str, session["resumed_utc"]))))
        if source["verification_problems"]:
            items.append(("Does not verify", "; ".join(source["verification_problems"])))
        blocks.append(Definitions(tuple(items)))

    software = dict(stats["software"])
    report_platform = software.pop("platform", None)
    recorded: dict[str, list[str]] = {}
    for session in sessions:
        for name, version in (session.get("versions") or {}).items():
            recorded.setdefault(name, [])
            if str(version) not in recorded[name]:
                recorded[name].append(str(version))
    names = list(software) + [n for n in recorded if n not in software]
    blocks.append(Subheading("Software"))
    blocks.append(
        Table(
            "Software versions",
            ("Package", "This report", "Recorded by the session(s)"),
            tuple(
                (
                    name,
                    software.get(name, MISSING),
                    ", ".join(recorded.get(name, [])) or MISSING,
                )
                for name in names
            ),
        )
    )
    platforms = list(dict.fromkeys(str(s["platform"]) for s in sessions if s.get("platform")))
    settings = stats["analysis"]
    blocks.append(Subheading("Machine and settings"))
    blocks.append(
        Definitions(
            (
                ("Report machine", report_platform or MISSING),
                ("Session machine(s)", ", ".join(platforms) or MISSING),
                (
                    "Analysis settings",
                    f"seed {settings['seed']}, {settings['bootstrap']} bootstrap resamples, "
                    f"confidence {settings['confidence']}, sigmoid {settings['sigmoid']}",
                ),
            )
        )
    )
    return tuple(blocks)


def figure_names(document: Outline) -> Sequence[str]:
    """The figures the outline shows, in order."""
    return [
        block.name
        for section in document.sections
        for block in section.blocks
        if isinstance(block, Figure)
    ]
