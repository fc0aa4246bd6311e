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
    if stats.get("prediction"):
        sections.append(
            Section(
                "prediction",
                "Where the results stand in the model's prediction",
                _prediction(stats),
            )
        )
    if not adaptive_only and stats.get("glmm"):
        # Issue 24: the mixed model is the first inference a reader meets.
        sections.append(Section("glmm", "Mixed model: conditions compared", _glmm(stats)))
    sections.append(
        Section("participants", "Success per participant and condition", _participants(stats))
    )
    if stats.get("response_times"):
        sections.append(Section("response-times", "Response times", _response_times(stats)))
    if not adaptive_only:
        sections += [
            Section("inference", "Participant-level check and per-presentation statistics",
                    _inference(stats)),
            Section("sdt", "Signal detection: d' and criterion c", _sdt(stats)),
            Section("gee", "GEE logistic model", _gee(stats)),
        ]
    if stats["psychometric"] is not None:
        sections.append(Section("psychometric", "Psychometric functions", _psychometric(stats)))
    if stats.get("population_psychometric"):
        sections.append(Section("population", "Population psychometric function",
                                _population(stats)))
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
                "Figure 13 and the between-condition tests (GLMM, omnibus, pairwise, d', GEE) are not "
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
        unit = f" ({procedure['unit']})" if procedure.get("unit") else ""
        log10 = procedure.get("scale") == "log10"
        headers = lead + ("Trials", "Stopped by")
        if procedure["method"] == "staircase":
            headers += ("Reversals", "Used", f"Threshold{unit}", f"95 % CI{unit}", "sd (steps)")
        else:
            headers += (
                f"{'Threshold' if log10 else 'Posterior mean'}{unit}",
                f"95 % interval{unit}",
                "Posterior sd" + (" (log10 units)" if log10 else unit),
            )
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
        label = procedure.get("parameter_label") or procedure["parameter"]
        blocks.append(
            Table(
                f"{procedure['name']}: threshold per participant ({label})",
                headers,
                tuple(rows),
            )
        )
        summary = procedure["summary"]
        if summary["n"]:
            space = f" {procedure['unit']}" if procedure.get("unit") else ""
            geometric = summary.get("statistic") == "geometric mean"
            blocks.append(
                Paragraph(
                    f"Across {summary['n']} participant(s): {summary.get('statistic', 'mean')} "
                    f"threshold {number(summary['mean'], 4)}{space}, t 95 % CI "
                    f"{interval(summary['ci_low'], summary['ci_high'], lambda v: number(v, 4))}"
                    f"{space}"
                    + (
                        " (the t interval of the mean log10 threshold, as levels)"
                        if geometric
                        else ""
                    )
                    + "."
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


_POSITIONS = {
    "within": "within",
    "above": "in the top 5 %",
    "below": "in the bottom 5 %",
}


def _prediction(stats: Mapping[str, Any]) -> tuple[Block, ...]:
    prediction = stats["prediction"]
    rows = prediction["rows"]
    outside = [r for r in rows if r["position"] != "within"]
    text = (
        f"The participant model's prediction for protocol {prediction['protocol']}: "
        f"{prediction['replicates']} simulated replications of this study "
        f"({prediction['participants']} new participants each from the protocol's population, "
        f"pressing through the simulated device; seed {prediction['seed']}; "
        f"{prediction['generated_with'] or 'psychoclick'}, `{prediction['command']}`). Each "
        f"statistic of Table 1 is placed among them: its percentile (mid-rank: ties count "
        f"half) and the predicted 5-95 % range; it is in the top (bottom) "
        f"{100 * prediction['tail']:.0f} % when fewer than that share of the simulated studies "
        f"are as high (low). "
        f"Were the model right, about {prediction['expected_outside']:.1f} of these "
        f"{len(rows)} statistics would lie outside by chance alone."
    )
    blocks: list[Block] = [Paragraph(text)]
    blocks.append(
        Table(
            "This session among the model's simulated studies (success %)",
            (
                "Condition",
                "Statistic",
                "This session",
                "Predicted median",
                "Predicted 5-95 %",
                "Percentile",
                "Simulated studies as high / as low (%)",
                "Where",
            ),
            tuple(
                (
                    r["condition"],
                    r["name"],
                    fixed(r["observed"]),
                    fixed(r["q50"]),
                    interval(r["q05"], r["q95"], fixed),
                    fixed(r["percentile"], 1),
                    f"{percent(r['fraction_at_or_above'])} / {percent(r['fraction_at_or_below'])}",
                    _POSITIONS[r["position"]],
                )
                for r in rows
            ),
        )
    )
    if outside:
        described = []
        for r in outside:
            above = r["position"] == "above"
            share = r["fraction_at_or_above" if above else "fraction_at_or_below"]
            described.append(
                f"{r['condition']} {r['name']} {fixed(r['observed'])} % (only {percent(share)} % "
                f"of the simulated studies are as {'high' if above else 'low'}; predicted 5-95 % "
                f"{interval(r['q05'], r['q95'], fixed)})"
            )
        blocks.append(
            Paragraph(
                f"{len(outside)} of {len(rows)} statistics are in the top or bottom "
                f"{100 * prediction['tail']:.0f} % (about {prediction['expected_outside']:.1f} "
                f"would be by chance): " + "; ".join(described) + "."
            )
        )
    else:
        blocks.append(Paragraph("Every statistic lies within the range the model predicts."))
    return tuple(blocks)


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


def _response_times(stats: Mapping[str, Any]) -> tuple[Block, ...]:
    times = stats["response_times"]

    def seconds(value: Any) -> str:
        return fixed(value, 2)

    def spread(row: Mapping[str, Any]) -> str:
        return interval(row["q1_s"], row["q3_s"], seconds)

    blocks: list[Block] = [
        Paragraph(
            times["description"]
            + (
                f" {times['n_without_rt']} analysed trial(s) have no response time."
                if times["n_without_rt"]
                else ""
            )
        ),
        Table(
            "Response time per condition (s)",
            (
                "Condition",
                "Trials",
                "Median (s)",
                "IQR (s)",
                "'yes': median (s)",
                "'yes': IQR (s)",
                "'no': median (s)",
                "'no': IQR (s)",
                "Participants",
                "Median of participants' medians (s)",
            ),
            tuple(
                (
                    r["condition"],
                    number(r["n"]),
                    seconds(r["median_s"]),
                    spread(r),
                    seconds(r["yes"]["median_s"]),
                    spread(r["yes"]),
                    seconds(r["no"]["median_s"]),
                    spread(r["no"]),
                    number(r["n_participants"]),
                    seconds(r["median_of_participant_medians_s"]),
                )
                for r in times["per_condition"]
            ),
        ),
        Table(
            "Response time per participant and condition (s)",
            ("Participant", "Condition", "Trials", "Median (s)", "IQR (s)"),
            tuple(
                (
                    r["participant"],
                    r["condition"],
                    number(r["n"]),
                    seconds(r["median_s"]),
                    spread(r),
                )
                for r in times["per_participant"]
            ),
        ),
    ]
    return tuple(blocks)


def _glmm(stats: Mapping[str, Any]) -> tuple[Block, ...]:
    g = stats["glmm"]
    catch = ", ".join(g["catch_conditions"])
    scope = (
        f"P('yes') on the stimulus conditions {', '.join(g['conditions'])}"
        + (f"; the catch condition {catch} is not a stimulus, and its 'yes' (a false alarm) "
           f"is treated by signal detection below" if catch else "")
    )
    if not g["computed"]:
        return (Paragraph(f"Binomial GLMM of {scope}: not computed ({g['reason']})."),)
    blocks: list[Block] = [
        Paragraph(
            f"The primary between-condition inference: a binomial generalized linear mixed "
            f"model (logit link; Moscatelli, Mezzetti and Lacquaniti 2012) of {scope}. "
            f"{g['formula']}, fitted by maximum likelihood ({g['approximation']}, as lme4's "
            f"glmer with nAGQ = {g['n_agq']}) to {g['n_observations']} trials from "
            f"{g['n_participants']} participants; log-likelihood "
            f"{fixed(g['log_likelihood'], 3)}. Participants are the random effects, so the "
            f"tests generalise to people, not to presentations."
        )
    ]
    selection = g["selection"]
    if selection is not None:
        kept = selection["chosen"] == "slopes"
        singular = " (singular fit)" if selection["slopes_singular"] else ""
        blocks.append(
            Paragraph(
                f"Random effects: {selection['slopes_formula']}{singular} against "
                f"{selection['intercept_formula']} (both Laplace): likelihood ratio "
                f"{fixed(selection['statistic'])}, df {selection['df']}, "
                f"{p_clause(selection['p_value'])}. The random condition effects are "
                + ("kept: the fit is not singular and p < " if kept else "dropped: ")
                + (f"{selection['alpha']:g} (Matuschek et al. 2017)." if kept else
                   ("the fit is singular (a variance or a correlation on its boundary)."
                    if selection["slopes_singular"] else
                    f"p >= {selection['alpha']:g} (Matuschek et al. 2017)."))
            )
        )
    if g["singular"]:
        blocks.append(
            Paragraph(
                "Singular fit: a random-effect variance is estimated at 0 (or a correlation "
                "at +-1); the data do not tell the participants apart on it."
            )
        )
    if g["separated"]:
        blocks.append(
            Paragraph(
                f"Complete separation: every trial of {', '.join(g['separated'])} has the same "
                f"answer, so its log-odds are infinite (shown as inf, without a Wald interval); "
                f"the likelihood-ratio tests stand."
            )
        )
    if g["contrasts"]:
        blocks.append(
            Table(
                "Pairwise contrasts of stimulus conditions: odds ratio of 'yes' a / b "
                "(Wald 95 % CI) and the likelihood-ratio test (primary), Holm over the pairs",
                ("a", "b", "Odds ratio", "OR 95 % CI", "LR chi2(1)", "p", "p (Holm)"),
                tuple(
                    (
                        c["condition_a"],
                        c["condition_b"],
                        number(c["odds_ratio"]),
                        interval(c["odds_ratio_ci_low"], c["odds_ratio_ci_high"]),
                        fixed(c["lrt_statistic"]),
                        p_value(c["p_value"]),
                        p_value(c["p_holm"]),
                    )
                    for c in g["contrasts"]
                ),
            )
        )
    lrt = g["condition_lrt"]
    if lrt is not None and len(g["contrasts"]) > 1:
        blocks.append(
            Paragraph(
                f"Condition as a whole: likelihood ratio {fixed(lrt['statistic'])}, df "
                f"{lrt['df']}, {p_clause(lrt['p_value'])}."
            )
        )
    blocks.append(
        Table(
            f"Fixed effects (log-odds of 'yes'; reference {g['reference']}): Wald z and "
            f"95 % intervals, profile likelihood and Wald",
            ("Term", "Estimate", "SE", "z", "p", "Profile CI", "Wald CI"),
            tuple(
                (
                    t["term"],
                    fixed(t["estimate"], 3),
                    fixed(t["std_error"], 3),
                    fixed(t["z_value"]),
                    p_value(t["p_value"]),
                    interval(t["ci_low"], t["ci_high"], lambda v: fixed(v)),
                    interval(t["wald_ci_low"], t["wald_ci_high"], lambda v: fixed(v)),
                )
                for t in g["fixed_effects"]
            ),
        )
    )
    blocks.append(
        Table(
            "P('yes') per condition: observed (all trials) and the model's for a participant "
            "whose random effects are 0 (Wald 95 % CI)",
            ("Condition", "Observed (%)", "Model (%)", "95 % CI (%)"),
            tuple(
                (
                    r["condition"],
                    percent(r["observed"]),
                    percent(r["p_yes"]),
                    interval(r["ci_low"], r["ci_high"], percent),
                )
                for r in g["probabilities"]
            ),
        )
    )
    random = "; ".join(
        f"{r['term']} SD {fixed(r['sd'], 3)}" for r in g["random_effects"]
    )
    correlations = "; ".join(
        f"correlation {c['term_a']} / {c['term_b']} {fixed(c['correlation'])}"
        for c in g["correlations"]
    )
    blocks.append(
        Paragraph(
            f"Random effects (log-odds, between participants): {random}"
            + (f"; {correlations}" if correlations else "")
            + "."
        )
    )
    return tuple(blocks)


def _population(stats: Mapping[str, Any]) -> tuple[Block, ...]:
    population = stats["population_psychometric"]
    level = f"{100 * stats['analysis']['confidence']:.0f} %"
    blocks: list[Block] = [
        Paragraph(
            "Every participant's trials in one binomial GLMM, the stimulus level as a covariate "
            "(Moscatelli, Mezzetti and Lacquaniti 2012): P(yes) = g + (1 - g - l) F(b0 + u0 + "
            "(b1 + u1) (t - c)), t = ln x for a positive parameter (the per-participant fits' "
            "axis), F the report's sigmoid, u0 a random intercept per participant and u1 a "
            "random slope where the data support it (its fit not singular and its "
            "likelihood-ratio p < 0.2, Matuschek et al. 2017). The guess g and lapse l are "
            "common to all participants and estimated with the rest by maximum likelihood, g "
            "in [0, 0.5] and l in [0, 0.1]; the catch trials are in the likelihood, their "
            "P(yes) being g. Threshold, slope and width are those of a participant whose "
            "random effects are 0 (the median participant), as the per-participant fits "
            "define them: the level where F = 0.5, dP(yes)/dx there, and the distance from "
            f"F = 0.05 to 0.95. Intervals ({level}): profile likelihood, every other parameter "
            "estimated again; they hold for adaptive designs too, whose levels depend on the "
            "answers before them (the likelihood does not depend on the rule that chose the "
            "levels). An end at 0 or inf is one the data do not bound."
        )
    ]
    per_participant = (stats.get("psychometric") or {}).get("fits") or []
    for f in population["fits"]:
        unit = f["unit"]
        in_unit = f" ({unit})" if unit else ""
        per_unit = f" (per {unit})" if unit else ""
        blocks.append(Subheading(f"{f['condition']} / {f['parameter_label']}"))
        if f["reason"]:
            blocks.append(Paragraph(f"Not summarised: {f['reason']}."))
            continue
        selection = f["selection"]
        random = f"random-intercept SD {fixed(f['intercept_sd'], 3)}"
        if f["slope_sd"] is not None:
            random += (f", random-slope SD {fixed(f['slope_sd'], 3)}, correlation "
                       f"{fixed(f['correlation'])}")
        blocks.append(
            Paragraph(
                f"{f['sigmoid']} F on {f['axis']}, random effects {f['random_effects']} "
                f"(random slope {'kept' if selection['chosen'] == 'slopes' else 'dropped'}: "
                f"likelihood ratio {fixed(selection['statistic'])}, df {selection['df']}, "
                f"{p_clause(selection['p_value'])}"
                + ("; its fit is singular" if selection["slopes_singular"] else "")
                + f"); {f['approximation']}; {f['n_trials']} stimulus and "
                f"{f['n_catch_trials']} catch trials from {f['n_participants']} participants; "
                f"log-likelihood {fixed(f['log_likelihood'], 2)}. Guess "
                f"{fixed(f['guess'], 3)}, lapse {fixed(f['lapse'], 3)}; {random} (on F's "
                f"argument); slope on the fitting axis b1 {fixed(f['axis_slope'], 3)} (Wald SE "
                f"{fixed(f['axis_slope_se'], 3)})."
            )
        )
        rows = [("population (GLMM)", number(f["threshold"], 4),
                 interval(f["threshold_ci_low"], f["threshold_ci_high"], lambda v: number(v, 4)),
                 number(f["slope"]), interval(f["slope_ci_low"], f["slope_ci_high"]),
                 number(f["width"]), interval(f["width_ci_low"], f["width_ci_high"]))]
        for r in per_participant:
            if (r["condition"], r["stimulus_parameter"]) != (f["condition"],
                                                             f["stimulus_parameter"]):
                continue
            who = "pooled (one observer)" if r["participant"] == "pooled" else r["participant"]
            rows.append((who, number(r["threshold"], 4),
                         interval(r["threshold_ci_low"], r["threshold_ci_high"],
                                  lambda v: number(v, 4)),
                         number(r["slope"]), MISSING, number(r["width"]),
                         interval(r["width_ci_low"], r["width_ci_high"])))
        blocks.append(
            Table(
                f"The population's function beside the per-participant fits ({level} "
                f"intervals: profile likelihood for the population, as in 'Psychometric "
                f"functions' for the others; the per-participant slope has none)",
                ("Fit", f"Threshold{in_unit}", "Threshold CI", f"Slope{per_unit}", "Slope CI",
                 f"Width{in_unit}", "Width CI"),
                tuple(rows),
            )
        )
    if population["notes"]:
        blocks.append(Bullets(tuple(population["notes"])))
    return tuple(blocks)


def _inference(stats: Mapping[str, Any]) -> tuple[Block, ...]:
    omnibus = stats["omnibus"]
    pairs = stats["pairwise"]
    blocks: list[Block] = []
    if pairs:
        blocks.append(
            Paragraph(
                "The robust non-parametric check, on the participants' success rates: the "
                "Wilcoxon signed-rank test per pair of stimulus conditions, Holm-corrected "
                "over the pairs. Difference = a - b of participants' success rates (percentage "
                "points, t 95 % CI); effect r = matched-pairs rank-biserial correlation "
                "(percentile bootstrap 95 % CI over participants)."
            )
        )
        blocks.append(
            Table(
                "Wilcoxon signed-rank test per pair of stimulus conditions",
                (
                    "a",
                    "b",
                    "n",
                    "Difference (pp)",
                    "Difference 95 % CI",
                    "Wilcoxon p",
                    "p (Holm)",
                    "effect r",
                    "r 95 % CI",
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
                    )
                    for r in pairs
                ),
            )
        )
    else:
        blocks.append(Paragraph("No pair of stimulus conditions to compare."))
    per_presentation = omnibus["method"] == "Cochran's Q"
    if omnibus["method"] is None:
        blocks.append(Paragraph(f"Omnibus test not computed: {omnibus['reason']}."))
    else:
        blocks.append(
            Paragraph(
                ("Per presentation (descriptive: counts presentations as independent, which "
                 "ten presentations from each person are not): " if per_presentation else "")
                + f"omnibus {omnibus['method']} ({omnibus['reason']}). "
                f"Statistic {number(omnibus['statistic'], 4)}, df {number(omnibus['df'])}, "
                f"{p_clause(omnibus['p_value'])}, over {omnibus['n_blocks']} blocks; "
                f"effect size {omnibus['effect_size_name']} = {number(omnibus['effect_size'])}."
            )
        )
    if pairs and any(r["mcnemar_p"] is not None for r in pairs):
        blocks.append(
            Table(
                "Per presentation (descriptive): exact McNemar test on the trials matched by "
                "participant x repetition, Holm over the pairs",
                ("a", "b", "Blocks", "a-only / b-only", "McNemar p", "p (Holm)"),
                tuple(
                    (
                        r["condition_a"],
                        r["condition_b"],
                        number(r["mcnemar_n_blocks"]),
                        f"{r['mcnemar_a_only']} / {r['mcnemar_b_only']}",
                        p_value(r["mcnemar_p"]),
                        p_value(r["mcnemar_p_holm"]),
                    )
                    for r in pairs
                    if r["mcnemar_p"] is not None
                ),
            )
        )
    return tuple(blocks)


def _sdt(stats: Mapping[str, Any]) -> tuple[Block, ...]:
    sdt = stats["sdt"]
    if not sdt["per_participant"]:
        return (Paragraph(f"Not computed: {sdt['reason']}."),)
    blocks: list[Block] = [Paragraph(sdt["reason"] + ".")]
    alarms = sdt.get("false_alarms")
    if alarms:
        blocks.append(
            Paragraph(
                f"The catch condition ({', '.join(alarms['conditions'])}) measures the "
                f"false-alarm rate, 'yes' with no stimulus: {alarms['false_alarms']} of "
                f"{alarms['trials']} catch trials ({percent(alarms['pooled_rate'])} %), from "
                f"{alarms['participants_with_false_alarms']} of {alarms['n_participants']} "
                f"participants; mean across participants {percent(alarms['mean_rate'])} % "
                f"(t 95 % CI "
                f"{interval(alarms['mean_rate_ci_low'], alarms['mean_rate_ci_high'], percent)}"
                f"), median {percent(alarms['median_rate'])} %. d' and c below set each "
                f"stimulus condition's hit rate against it."
            )
        )
    return (
        *blocks,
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
    # One unit for the whole table when every fit varies parameters of one unit (the usual
    # case: U_B (m/s)); otherwise each threshold and width carries its own.
    units = {str(r.get("unit") or "") for r in fits}
    shared = units.pop() if len(units) == 1 else None
    header_unit = f" ({shared})" if shared else ""

    def level(row: Mapping[str, Any], text: str) -> str:
        """A shown threshold or width, with its unit when the header has none."""
        own = row.get("unit")
        return text if shared is not None or not own or text == MISSING else f"{text} {own}"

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
                f"Threshold{header_unit}",
                f"Threshold 95 % CI{header_unit}",
                f"Width{header_unit}",
                f"Width 95 % CI{header_unit}",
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
                    level(r, number(r["threshold"], 4)),
                    level(r, interval(r["threshold_ci_low"], r["threshold_ci_high"])),
                    level(r, number(r["width"])),
                    level(r, interval(r["width_ci_low"], r["width_ci_high"])),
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
    people = [r for r in fits if r["participant"] != "pooled"]
    steep = [r for r in people if "width" in (r.get("not_identified") or [])]
    if steep:
        blocks.append(
            Paragraph(
                f"{len(steep)} of {len(people)} participants' slope and width are not identified "
                f"by their data ({', '.join(str(r['participant']) for r in steep)}): each fits "
                f"as well as a step between or on the levels tested, so only an upper limit of "
                f"the width is known. Levels closer together around the threshold (or more "
                f"trials there) would measure it; the thresholds keep their (profile-likelihood) intervals."
            )
        )
    # identification_note names who and which condition itself.
    notes = [note for r in fits if (note := identification_note(r))]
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
