"""The session data format: file names, the columns of ``trials.csv`` and ``traces.parquet``
with their types and units, and the reference statistics. One definition, read by every
writer and reader in psychoclick (runner, store, recording, replay, replications);
``analysis/`` reads the same facts from the files. ``docs/data-format.md`` documents it and
is tested against it (tests/session/test_format.py).

Pure data: importing this module costs nothing (no numpy, no pandas).
COMPONENTS (psychoclick.components) names the (d,q) columns.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from psychoclick.components import COMPONENTS

# ------------------------------------------------------------------ versions

FORMAT_VERSION = 3
"""session.json's ``format_version``: what this psychoclick writes. Every version's changes
are in docs/data-format.md ("Format versions"); a session without the key is format 1 or 2
(told apart by trials.csv's header: format 2 has ``response_key`` and ``rt_s``)."""

# ------------------------------------------------------------------ files of a session

PROTOCOL_FILE = "protocol.yaml"
"""The resolved protocol (every default applied, population inlined): what the session runs."""
SESSION_FILE = "session.json"
"""Seed, protocol sha256, versions, platform, times, status."""
TRIALS_FILE = "trials.csv"
"""One row per trial, appended and fsync'ed as each trial ends."""
TRACE_PARTS_DIR = "traces"
"""One Arrow file per trial while the session runs."""
TRACES_FILE = "traces.parquet"
"""The merged 10 kHz traces of a complete session."""
RECORDING_FILE = "recording.rrd"
"""The rerun recording."""
PLATE_FILE = "plate.yaml"
"""A copy of the protocol's plate file, when it names one."""

Kind = Literal["str", "int", "float", "bool"]


@dataclass(frozen=True, kw_only=True)
class Column:
    """One column: its name, type, unit ("" if none) and meaning."""

    name: str
    kind: Kind
    unit: str = ""
    meaning: str = ""


def _c(name: str, kind: Kind, unit: str = "", meaning: str = "") -> Column:
    return Column(name=name, kind=kind, unit=unit, meaning=meaning)


# ----------------------------------------------------------------------- trials.csv

#: the tactile features of a trial (psychoclick.device.tactile.TactileFeatures), in order
FEATURE_COLUMNS: tuple[Column, ...] = (
    _c("lateral_step_n", "float", "N", "tangential-force change at f2 (the click's size)"),
    _c("lateral_step_duration_s", "float", "s", "10-90 % duration of that change"),
    _c("lateral_step_rate_n_s", "float", "N/s", "its mean rate"),
    _c("friction_drop", "float", "", "friction reduction at f2 (fraction of mu0)"),
    _c("max_friction_drop", "float", "", "largest friction reduction of the press"),
    _c("onset_step_n", "float", "N", "tangential-force change at f1 (switch-on)"),
    _c("onset_step_duration_s", "float", "s", "10-90 % duration of that change"),
    _c("t_stimulus_s", "float", "s", "time of the change at f2 from the trial start"),
)

#: the columns of blocked, counterbalanced, repeating, rated and two-interval designs
#: (format 3 added them with the hash chain; empty where they do not apply)
DESIGN_COLUMNS: tuple[Column, ...] = (
    _c("block_name", "str", "", "the block's name in a blocked design (the condition's, when "
                                "each condition is a block), else empty"),
    _c("counterbalance_row", "int", "", "the participant's row of the counterbalancing "
                                        "design (design.counterbalance), else empty"),
    _c("valid", "bool", "", "the press met the validity rule (no flag of design.invalid_if: "
                            "by default it reached f1); False rows are not analysed"),
    _c("repeat_of", "int", "", "the trial_index of the invalid trial this one presents again "
                               "(design.repeat_invalid), else empty"),
    _c("confidence", "int", "", "the confidence rating after the answer, on the protocol's "
                                "scale (response.confidence), else empty"),
    _c("stimulus_interval", "int", "", "2IFC: the interval (1 or 2) that held the condition's "
                                       "stimulus; response names one; empty for yes/no"),
    _c("second_interval_start_s", "float", "s", "2IFC: where the second interval's press "
                                                "starts on the trial's time (t_s of its "
                                                "traces), else empty"),
    _c("reference_condition", "str", "", "2IFC: the other interval's condition (the "
                                         "reference), else empty"),
    _c("reference_seed", "int", "", "2IFC: the reference press's device seed, else empty"),
    _c("reference_flags", "str", "", "2IFC: the reference press's flags, else empty"),
    _c("reference_peak_force_n", "float", "N", "2IFC: the reference press's peak force, else "
                                               "empty"),
    _c("reference_stimulus_n", "float", "N", "2IFC: the participant model's effective "
                                             "stimulus of the reference press"),
)

TRIAL_COLUMNS: tuple[Column, ...] = (
    _c("session", "str", "", "the session's name (session.json's 'session': its directory's "
                             "name when it was created)"),
    _c("participant", "str", "", "participant id (e.g. P01)"),
    _c("trial_index", "int", "", "0-based index within the participant's run (practice included)"),
    _c("block", "int", "", "repetition block (practice = -1)"),
    _c("condition", "str", "", "condition name (C0, C1, C2, user-defined; C1@0.1 for a level)"),
    _c("is_practice", "bool", "", "recorded but not analysed"),
    _c("is_catch", "bool", "", "catch trial: the correct answer is no (C0 in the paper)"),
    _c("response", "str", "", "yes / no; 2IFC: 1 / 2, the interval named"),
    _c("response_key", "str", "", "the key a person answered with, as typed (y, N, ...; the "
                                  "line if answers were piped in); empty for the participant model"),
    _c("rt_s", "float", "s", "response time: from the end of the press (the prompt) to that key, "
                             "monotonic clock, pauses excluded; empty for the participant model"),
    _c("responder", "str", "", "who answered: 'model' (the participant model) or 'human' (a "
                               "person at the terminal); session.json's 'responder'"),
    _c("correct", "bool", "", "response == (no if is_catch else yes); 2IFC: response == "
                              "stimulus_interval"),
    _c("stimulus_parameter", "str", "", "the trial parameter a design varies (e.g. u_b_m_s), else empty"),
    _c("stimulus_level", "float", "", "its value for this trial, in its unit, else empty"),
    _c("procedure", "str", "", "adaptive designs: the staircase or QUEST that chose the level, else empty"),
    _c("f1_n", "float", "N", "switch-on threshold f1"),
    _c("f2_n", "float", "N", "inversion threshold f2"),
    _c("u_b_m_s", "float", "m/s", "bending set-point amplitude"),
    _c("u_l_m_s", "float", "m/s", "longitudinal set-point amplitude"),
    _c("ellipse_phase_deg", "float", "deg", "phase of U_B ahead of U_L"),
    _c("drive_frequency_hz", "float", "Hz", "drive frequency"),
    _c("t_f1_s", "float", "s", "time f1 was crossed, from the trial start (empty if never)"),
    _c("t_f2_s", "float", "s", "time f2 was crossed (empty if never)"),
    _c("t_release_s", "float", "s", "time of the release (empty if never)"),
    _c("flags", "str", "", "';'-separated flags: no_f1, no_f2, no_release; empty if none"),
    _c("peak_force_n", "float", "N", "peak normal force of the press"),
    *FEATURE_COLUMNS,
    _c("stimulus_n", "float", "N", "the participant model's effective stimulus (its largest event)"),
    _c("p_yes", "float", "", "the participant model's P(yes); 2IFC: P(correct) (empty for a "
                             "human)"),
    _c("seed", "int", "", "the trial's device seed (entropy of its SeedSequence), 0 to 2^63-1: "
                          "read it as text or int64, never as a double"),
    *DESIGN_COLUMNS,
    _c("wall_time_utc", "str", "", "wall-clock time the row was written; drop wall_* columns "
                                   "for deterministic comparisons"),
    _c("row_sha256", "str", "", "the record's hash chain: sha256 of the previous row's hash and "
                                "this row's other cells as written (docs/data-format.md); never "
                                "edit a row"),
)

TRIAL_COLUMN_NAMES: tuple[str, ...] = tuple(c.name for c in TRIAL_COLUMNS)
#: the row values the press alone determines (its seed, spec and press): what a trial
#: recomputed from its seed must reproduce exactly (a resume's trace repair)
PHYSICAL_COLUMNS: tuple[str, ...] = ("t_f1_s", "t_f2_s", "t_release_s", "flags", "peak_force_n",
                                     *(c.name for c in FEATURE_COLUMNS),
                                     "second_interval_start_s", "reference_flags",
                                     "reference_peak_force_n")
#: trials.csv's header in each format version (docs/data-format.md, "Format versions"):
#: 1 had no response_key, rt_s, onset_step_duration_s; 2 no responder, row_sha256
#: 3 added responder, row_sha256 and the design and 2IFC columns (DESIGN_COLUMNS)
_V3_ADDED = ("responder", "row_sha256", *(c.name for c in DESIGN_COLUMNS))
_V2_COLUMNS = tuple(c for c in TRIAL_COLUMN_NAMES if c not in _V3_ADDED)
FORMAT_COLUMNS: dict[int, tuple[str, ...]] = {
    1: tuple(c for c in _V2_COLUMNS if c not in ("response_key", "rt_s", "onset_step_duration_s")),
    2: _V2_COLUMNS,
    3: TRIAL_COLUMN_NAMES,
}
#: who answers a session's presses (session.json's ``responder``, every row's column)
RESPONDERS: tuple[str, ...] = ("model", "human")
#: columns that depend on the wall clock, not on the seed
WALL_CLOCK_PREFIX = "wall_"
#: columns that differ between two runs of one seed besides the wall clock: the session's
#: name and the hash chain (which seals the wall clock and the name too)
RUN_COLUMNS: tuple[str, ...] = ("session", "row_sha256")


def seed_columns(columns) -> list[str]:
    """The columns of ``columns`` that the seed determines: two sessions run with one seed
    (or a session and its resumed twin) are equal in these."""
    return [c for c in columns if not c.startswith(WALL_CLOCK_PREFIX) and c not in RUN_COLUMNS]


def trial_column(name: str) -> Column:
    """The column ``name`` of trials.csv (KeyError if it is none)."""
    return _BY_NAME[name]


def columns_of_kind(kind: Kind) -> frozenset[str]:
    """The trials.csv columns of one type."""
    return frozenset(c.name for c in TRIAL_COLUMNS if c.kind == kind)


_BY_NAME = {c.name: c for c in TRIAL_COLUMNS}

TRUE_TEXT = "True"
FALSE_TEXT = "False"
"""How trials.csv writes booleans."""

# ------------------------------------------------------------------- traces.parquet


SETPOINT_COLUMNS: tuple[str, ...] = tuple(f"ref_{c}_m_s" for c in COMPONENTS)
VELOCITY_COLUMNS: tuple[str, ...] = tuple(f"u_{c}_m_s" for c in COMPONENTS)
VOLTAGE_COLUMNS: tuple[str, ...] = tuple(f"v_{c}_v" for c in COMPONENTS)

#: float32 columns of a trace, in order
TRACE_FLOATS: tuple[str, ...] = ("force_n", *SETPOINT_COLUMNS, *VELOCITY_COLUMNS,
                                 *VOLTAGE_COLUMNS, "friction_coefficient", "lateral_force_n")

TRACE_COLUMNS: tuple[Column, ...] = (
    _c("participant", "str", "", "participant id"),
    _c("trial_index", "int", "", "the trial's index (a row of trials.csv)"),
    _c("t_s", "float", "s", "time from the trial start"),
    _c("state", "int", "", "0 idle, 1 on after f1, 2 after f2, 3 released"),
    _c("force_n", "float", "N", "measured normal force"),
    *(_c(n, "float", "m/s", f"set-point of U_{c[0].upper()}{c[1]}") for n, c in zip(SETPOINT_COLUMNS, COMPONENTS, strict=True)),
    *(_c(n, "float", "m/s", f"measured U_{c[0].upper()}{c[1]}") for n, c in zip(VELOCITY_COLUMNS, COMPONENTS, strict=True)),
    *(_c(n, "float", "V", f"voltage V_{c[0].upper()}{c[1]}") for n, c in zip(VOLTAGE_COLUMNS, COMPONENTS, strict=True)),
    _c("friction_coefficient", "float", "", "the finger's friction coefficient"),
    _c("lateral_force_n", "float", "N", "tangential stimulus force on the finger: the ellipse's "
                                        "push plus the shear the friction drop releases"),
)
TRACE_COLUMN_NAMES: tuple[str, ...] = tuple(c.name for c in TRACE_COLUMNS)

#: the stored window of a trial's trace: from this long before f1 to this long after the release
TRACE_BEFORE_S = 0.02
TRACE_AFTER_S = 0.05

# --------------------------------------------------------------- the reference table

#: statistics a protocol's ``reference`` block may give per condition (the Table 1 columns)
REFERENCE_STATISTICS: tuple[str, ...] = ("n_participants", "median_pct", "std_pct", "mean_pct",
                                         "q1_pct", "q3_pct", "min_pct", "max_pct")

# --------------------------------------------------------------------------- status

#: a session's life: running -> finalizing -> complete, or aborted (resumable). "complete"
#: is written only once every file verifies (psychoclick.session.verify).
SESSION_STATUSES: tuple[str, ...] = ("running", "finalizing", "complete", "aborted")
