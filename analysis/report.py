"""``psychoclick report``: the statistics report of one or more pooled sessions.

The only module here that writes files. It loads the data (:mod:`analysis.io`), computes every
number (:mod:`analysis.table`, :mod:`analysis.mixed_model`, :mod:`analysis.inference`,
:mod:`analysis.sdt`, :mod:`analysis.parametric`, :mod:`analysis.population`), gathers them into
one JSON-safe mapping written as ``stats.json``, then draws the figures and renders the
documents from that mapping alone.
Outputs are deterministic for identical inputs and settings: no timestamps, seeded bootstraps.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from analysis import render, sections
from analysis.adaptive import analyse_adaptive, read_design
from analysis.adaptive_figures import track_figure
from analysis.errors import ReportError, ReportWarning
from analysis.figures import figure13, figure13_order, psychometric_figure
from analysis.inference import gee_logistic, is_balanced, omnibus_test, pairwise_tests
from analysis.io import PROTOCOL_FILE, Dataset, SessionSource, load_sessions
from analysis.mixed_model import analyse_conditions, glmm_table
from analysis.parametric import ParametricResult, fit_parametric, parametric_trials
from analysis.population import analyse_population, population_table
from analysis.prediction import (
    matching_prediction,
    protocol_fingerprint,
    read_prediction,
    where_it_stands,
)
from analysis.provenance import software_versions
from analysis.psychometric import SIGMOIDS, Sigmoid
from analysis.response_times import response_times
from analysis.sdt import false_alarm_summary, sdt_description, sdt_summary, sdt_table
from analysis.serialize import dumps, to_jsonable
from analysis.table import participant_rates, reference_comparison, table1
from analysis.text import cut, shown
from psychoclick.errors import OutputPathError
from psychoclick.record.staging import staged_directory

FORMATS = ("html", "md")
SCHEMA = "psychoclick-report/1"
DEFAULT_BOOTSTRAP = 1000
# Each resample refits every interval: 1e5 already takes minutes on a large pooled study,
# and more adds nothing a 95 % interval can show.
MAX_BOOTSTRAP = 100_000
CONFIDENCE = 0.95


@dataclass(frozen=True, kw_only=True)
class ReportResult:
    """What :func:`report` wrote: the output directory, every file, and the numbers."""

    out_dir: Path
    files: Mapping[str, Path]  # e.g. "stats.json" -> path
    stats: Mapping[str, Any]  # the content of stats.json
    table1: pd.DataFrame
    warnings: tuple[str, ...]  # data warnings raised while loading (also in stats["notes"])


def report(
    session_dirs: Sequence[Path | str],
    out: Path | None = None,
    formats: Sequence[str] = FORMATS,
    *,
    bootstrap: int = DEFAULT_BOOTSTRAP,
    seed: int = 0,
    sigmoid: Sigmoid = "normal",
    predictions: Sequence[Path | str] = (),
    allow_repeated_seeds: bool = False,
) -> ReportResult:
    """Analyse and pool ``session_dirs`` and write the report into ``out``.

    ``out`` defaults to ``<first session dir>/report``. ``formats``: any of "html", "md" (the
    CSV tables, ``stats.json`` and the figures are always written). ``bootstrap`` resamples
    are drawn (1 to :data:`MAX_BOOTSTRAP`) for the rank-biserial and psychometric intervals,
    from ``seed`` (a non-negative integer). Raises :class:`ReportError` for missing or
    malformed input, or an ``out`` that cannot be a directory, before writing anything;
    dropped trials raise a :class:`~analysis.errors.ReportWarning` and are counted in
    ``stats.json``. ``predictions``: model prediction files (:mod:`analysis.prediction`); the
    one made for the session's protocol places its Table 1 among the simulated studies.
    ``stats.json``. Two sources whose trials have the same seeds (one session run twice) are
    refused unless ``allow_repeated_seeds``.
    """
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise ReportError(
            f"unknown report format(s) {', '.join(map(shown, unknown))} (choose from html, md)"
        )
    if sigmoid not in SIGMOIDS:
        raise ReportError(f"'sigmoid' must be one of {', '.join(SIGMOIDS)} (got {shown(sigmoid)})")
    if (
        isinstance(bootstrap, bool)
        or not isinstance(bootstrap, int | np.integer)
        or not (1 <= bootstrap <= MAX_BOOTSTRAP)
    ):
        raise ReportError(
            f"'bootstrap' must be an integer from 1 to {MAX_BOOTSTRAP} (got {shown(bootstrap)})"
        )
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ReportError(f"'seed' must be a non-negative integer (got {shown(seed)})")
    if not session_dirs:
        raise ReportError("no session directory given: pass at least one SESSION_DIR")
    if out is None:
        first = Path(session_dirs[0])
        out = (first.parent if first.is_file() else first) / "report"
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ReportError(f"{out}: exists and is not a directory (the report needs a directory)")

    read_predictions = [read_prediction(path) for path in predictions]
    with _forwarded_warnings() as caught:
        dataset = load_sessions(list(session_dirs), allow_repeated_seeds=allow_repeated_seeds)
    data_warnings = tuple(caught)
    designs = [read_design(source.directory / PROTOCOL_FILE) for source in dataset.sources]
    adaptive_sources = [
        (source.trials_csv, design, dataset.trials[dataset.trials["source"] == index])
        for index, (source, design) in enumerate(zip(dataset.sources, designs, strict=True))
        if design is not None
    ]
    adaptive = analyse_adaptive(adaptive_sources) if adaptive_sources else None
    if not adaptive_sources:
        design = "constant"
    else:
        design = "adaptive" if len(adaptive_sources) == len(dataset.sources) else "mixed"

    try:
        with staged_directory(out, "report", replaceable=_is_report,
                              on_cleaned=_said_cleaned) as stage:
            written = _write(stage, dataset, data_warnings, design, adaptive, formats,
                             read_predictions, bootstrap=bootstrap, seed=seed,
                             sigmoid=sigmoid)
    except OutputPathError as exc:
        raise ReportError(str(exc)) from None
    except OSError as exc:
        raise ReportError(f"{out}: cannot write the report ({exc.strerror}); nothing was "
                          f"changed there") from None
    # the files as they are now: in ``out``, which the staging directory became
    files = {name: out / path.relative_to(stage) for name, path in written.files.items()}
    return replace(written, out_dir=out, files=files)


def _is_report(path: Path) -> bool:
    """A directory an earlier report wrote (its stats.json), which a new report replaces."""
    return (path / "stats.json").is_file()


def _said_cleaned(names: list[str]) -> None:
    warnings.warn(f"removed what killed reports left: {', '.join(names)}", ReportWarning,
                  stacklevel=4)


def _write(out: Path, dataset, data_warnings, design: str, adaptive, formats,
           read_predictions, *, bootstrap: int, seed: int, sigmoid: Sigmoid) -> ReportResult:
    """Analyse ``dataset`` and write every file of the report into ``out`` (the staging
    directory)."""
    jitter_seed, effect_seed, psychometric_seed = np.random.SeedSequence(seed).spawn(3)
    stats, tables, parametric = _analyse(
        dataset,
        bootstrap=bootstrap,
        seed=seed,
        sigmoid=sigmoid,
        effect_rng=np.random.default_rng(effect_seed),
        psychometric_seed=psychometric_seed,
        between_conditions=design != "adaptive",
    )
    stats["design"] = design
    stats["adaptive"] = adaptive
    stats["response_times"] = response_times(dataset.trials, dataset.conditions)
    stats["prediction"] = None
    prediction, mismatch = matching_prediction(
        read_predictions,
        [protocol_fingerprint(s.protocol_yaml) if s.protocol_yaml else None for s in dataset.sources],
        stats["protocol"]["names"],
    )
    if prediction is not None and design != "adaptive":
        stats["prediction"] = where_it_stands(prediction, tables["table1.csv"].to_dict("records"))
    if mismatch:
        stats["notes"].append(mismatch)
    if design == "mixed":
        stats["notes"].append(
            "some sources are adaptive and some are not: the between-condition tests pool "
            "the adaptive sources' trials, whose levels the procedures chose"
        )
    stats["notes"] = list(data_warnings) + stats["notes"]

    files: dict[str, Path] = {}
    for name, frame in tables.items():
        files[name] = out / name
        frame.to_csv(files[name], index=False)

    figures = []
    if design != "adaptive":
        reference = dataset.reference
        order = figure13_order(dataset.conditions, list(reference.table) if reference else None)
        medians = {
            c: row["median_pct"]
            for c, row in (reference.table.items() if reference else ())
            if "median_pct" in row
        }
        stats["figure13"] = {"order": list(order), "reference_medians_pct": medians}
        figures.append(
            figure13(
                tables["per_participant.csv"],
                order,
                out,
                rng=np.random.default_rng(jitter_seed),
                reference_medians_pct=medians,
            )
        )
    for procedure in (adaptive or {}).get("procedures", []):
        if procedure["tracks"]:
            figures.append(track_figure(procedure, out))
    if parametric is not None and parametric.panels:
        figures.append(psychometric_figure(parametric.panels, out))
    assets = {}
    for figure in figures:
        files[figure.png.name], files[figure.svg.name] = figure.png, figure.svg
        assets[figure.name] = render.FigureAsset(
            png_name=figure.png.name, svg=figure.svg.read_bytes()
        )

    stats["files"] = sorted([*files, "stats.json", *(f"report.{f}" for f in formats)])
    safe = to_jsonable(stats)
    files["stats.json"] = out / "stats.json"
    files["stats.json"].write_text(dumps(safe), encoding="utf-8")

    document = sections.outline(safe)
    if "md" in formats:
        files["report.md"] = out / "report.md"
        files["report.md"].write_text(render.to_markdown(document, assets), encoding="utf-8")
    if "html" in formats:
        files["report.html"] = out / "report.html"
        files["report.html"].write_text(render.to_html(document, assets), encoding="utf-8")
    return ReportResult(
        out_dir=out,
        files=dict(sorted(files.items())),
        stats=safe,
        table1=tables["table1.csv"],
        warnings=data_warnings,
    )


@contextmanager
def _forwarded_warnings() -> Iterator[list[str]]:
    """Collect warning messages for the report's notes while still showing them to the caller."""
    messages: list[str] = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            yield messages
    finally:
        # Also when loading fails: the warnings may explain the error.
        for warning in caught:
            messages.append(str(warning.message))
            warnings.warn_explicit(
                warning.message, warning.category, warning.filename, warning.lineno
            )


def _analyse(
    dataset: Dataset,
    *,
    bootstrap: int,
    seed: int,
    sigmoid: Sigmoid,
    effect_rng: np.random.Generator,
    psychometric_seed: np.random.SeedSequence,
    between_conditions: bool = True,
) -> tuple[dict[str, Any], dict[str, pd.DataFrame], ParametricResult | None]:
    """Every number of the report, as a mapping, plus the tables written as CSV.

    ``between_conditions=False`` (adaptive-only data: the procedures chose the levels) leaves
    out the tests between conditions (GLMM, omnibus, pairwise, d', GEE): ``None`` in the
    mapping. The GLMM, the omnibus and the pairwise tests compare the stimulus conditions
    among themselves; the catch conditions enter through d' (their false-alarm rate).
    """
    trials, conditions = dataset.trials, dataset.conditions
    notes: list[str] = []

    rates = participant_rates(trials, conditions)
    summary = table1(rates, conditions)
    balanced = is_balanced(rates, dataset.participants, conditions)
    omnibus = pairwise = sdt = gee = mixed = None
    stimulus = [c for c in conditions if c not in dataset.catch_conditions]
    if between_conditions:
        mixed = analyse_conditions(
            trials, conditions, dataset.catch_conditions, dataset.participants,
            confidence=CONFIDENCE,
        )
        stimulus_balanced = is_balanced(
            rates[rates["condition"].isin(stimulus)], dataset.participants, stimulus
        )
        omnibus = omnibus_test(trials, rates, dataset.participants, stimulus)
        pairwise = pairwise_tests(
            trials, rates, stimulus, balanced=stimulus_balanced, rng=effect_rng,
            n_bootstrap=bootstrap,
        )
        sdt = sdt_table(rates, conditions, dataset.catch_conditions)
        gee = gee_logistic(trials, conditions, dataset.catch_conditions)

    parametric = population = None
    if not parametric_trials(trials).empty:
        parametric = fit_parametric(
            trials, conditions, sigmoid=sigmoid, bootstrap=bootstrap, seed=psychometric_seed
        )
        # the same GLMM machinery on the levels: the population's function beside them
        population = analyse_population(trials, conditions, sigmoid=sigmoid,
                                        confidence=CONFIDENCE)

    seen = rates.groupby("participant")["condition"].apply(set)
    for participant in dataset.participants:
        missing = [c for c in conditions if c not in seen[participant]]
        if missing:
            notes.append(
                f"participant {cut(participant)} has no trials in {cut(', '.join(missing), 200)}"
            )
    if len(dataset.participants) == 1:
        notes.append(
            "a single participant: across-participant spreads (std, intervals) are undefined"
        )
    for source in dataset.sources:
        status = (source.session_json or {}).get("status")
        if status is not None and status != "complete":
            notes.append(
                f"{source.directory}: session status is {shown(status)}; data may be incomplete"
            )
    names = list(dict.fromkeys(s.protocol_name for s in dataset.sources if s.protocol_name))
    if len(names) > 1:
        notes.append(f"sources come from different protocols: {', '.join(cut(n) for n in names)}")

    reference = None
    if dataset.reference is not None:
        # In the data's condition order, so that the two tables read side by side.
        given = dataset.reference.table
        ordered = {c: given[c] for c in conditions if c in given}
        ordered |= {c: v for c, v in given.items() if c not in ordered}
        reference = {
            "source": dataset.reference.source,
            "path": dataset.reference.path,
            "table": ordered,
            "comparison": reference_comparison(summary, ordered),
        }

    n_per_condition = trials.groupby("condition").size()
    participants_per_condition = rates.groupby("condition").size()
    stats: dict[str, Any] = {
        "schema": SCHEMA,
        "title": f"psychoclick report: {', '.join(names) or 'trials.csv data'}",
        "protocol": {
            "names": names,
            "seeds": list(dict.fromkeys(s.seed for s in dataset.sources if s.seed is not None)),
        },
        "software": software_versions(),
        "analysis": {
            "seed": seed,
            "bootstrap": bootstrap,
            "confidence": CONFIDENCE,
            "sigmoid": sigmoid,
        },
        "provenance": [_source_record(i, s) for i, s in enumerate(dataset.sources)],
        "data": {
            "n_rows": dataset.n_rows,
            "n_practice_excluded": dataset.n_practice,
            "n_missing_id_dropped": dataset.n_missing_id,
            "n_unreadable_response_dropped": dataset.n_unreadable_response,
            "n_analysed": len(trials),
            "n_participants": len(dataset.participants),
            "participants": dataset.participants,
            "balanced": balanced,
            "catch_sources": list(
                dict.fromkeys(c for s in dataset.sources for c in s.catch_sources)
            ),
            "conditions": [
                {
                    "name": c,
                    "catch": c in dataset.catch_conditions,
                    "n_trials": int(n_per_condition[c]),
                    "n_participants": int(participants_per_condition[c]),
                }
                for c in conditions
            ],
        },
        "per_participant": rates,
        "table1": summary,
        "reference": reference,
        "glmm": mixed,
        "omnibus": omnibus,
        "pairwise": pairwise,
        "sdt": None
        if sdt is None
        else {
            "reason": sdt_description(sdt, conditions, dataset.catch_conditions),
            "per_participant": sdt,
            "summary": sdt_summary(sdt, conditions),
            "false_alarms": false_alarm_summary(rates, dataset.catch_conditions),
        },
        "gee": gee,
        "psychometric": None
        if parametric is None
        else {"sigmoid": sigmoid, "fits": list(parametric.rows), "notes": list(parametric.notes)},
        "population_psychometric": population,
        "notes": notes,
    }
    tables = {"table1.csv": summary, "per_participant.csv": rates}
    if between_conditions:
        tables |= {"glmm.csv": glmm_table(mixed), "pairwise.csv": pairwise, "sdt.csv": sdt}
    if parametric is not None:
        # A CSV cell holds text: the list of non-identified parameters is written as
        # at_bound is, ';'-separated (stats.json keeps the list).
        tables["psychometric.csv"] = pd.DataFrame(
            [row | {"not_identified": ";".join(row["not_identified"])} for row in parametric.rows]
        )
        tables["population_psychometric.csv"] = population_table(population)
    return stats, tables, parametric


def _source_record(index: int, source: SessionSource) -> dict[str, Any]:
    return {
        "index": index,
        "directory": source.directory,
        "trials_csv": source.trials_csv,
        "trials_sha256": source.trials_sha256,
        "protocol_yaml": source.protocol_yaml,
        "protocol_sha256": source.protocol_sha256,
        "protocol_name": source.protocol_name,
        "seed": source.seed,
        "session": source.session_json,
        "n_rows": source.n_rows,
        "n_practice": source.n_practice,
        "n_missing_id": source.n_missing_id,
        "n_unreadable_response": source.n_unreadable_response,
        "n_analysed": source.n_analysed,
        "catch_sources": source.catch_sources,
        "verification_problems": source.problems,
        "n_invalid": source.n_invalid,
        "n_repeats": source.n_repeats,
        "design": dict(source.design),
    }
