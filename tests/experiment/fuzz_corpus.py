"""Malformed protocol, plate and population files (issue 13): each must give exit 1 from
``psychoclick validate`` (protocols) or a PsychoclickError from ``load_plate`` /
``load_population``, one line per problem, no traceback, within 2 s.

``CASES`` is a list of ``(name, text or bytes, expected words)``. The name's prefix says
which loader reads the file (``protocol-``, ``plate-``, ``population-``); the expected words
are one fragment per expected error line (as many lines as fragments, each fragment on its
own line). Most cases are the shipped files with one hostile change.
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAPER = (ROOT / "protocols" / "paper.yaml").read_text()
STAIRCASE = (ROOT / "protocols" / "ub_staircase.yaml").read_text()
THRESHOLD = (ROOT / "protocols" / "ub_threshold.yaml").read_text()
POPULATION = (ROOT / "psychoclick" / "participant" / "data" / "population_paper.yaml").read_text()
PLATE = ("bending:      {resonance_hz: 34100, bandwidth_rad_s: 440, gain_m_s_per_v: 0.04667}\n"
         "longitudinal: {resonance_hz: 34250, bandwidth_rad_s: 377, gain_m_s_per_v: 0.04}\n")
MINIMAL = ("name: m\nparticipants: {count: 5}\nconditions:\n  C0: {catch: true}\n"
           "  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}\n")


def _sub(base: str, old: str, new: str) -> str:
    assert old in base, old
    return base.replace(old, new, 1)


#: the line of protocols/paper.yaml's seed (its header comments may grow)
_SEED_LINE = next(i for i, t in enumerate(PAPER.splitlines(), 1) if t.startswith("seed:"))


def paper(old: str, new: str) -> str:
    return _sub(PAPER, old, new)


def staircase(old: str, new: str) -> str:
    return _sub(STAIRCASE, old, new)


def threshold(old: str, new: str) -> str:
    return _sub(THRESHOLD, old, new)


def plate(old: str, new: str) -> str:
    return _sub(PLATE, old, new)


def population(old: str, new: str) -> str:
    return _sub(POPULATION, old, new)


def population_value(key: str, new: str) -> str:
    """The population file with ``key``'s value replaced (fitted values change with each
    calibration)."""
    import re

    text, n = re.subn(rf"(?m)^{key}: .*$", f"{key}: {new}", POPULATION, count=1)
    assert n == 1, key
    return text


def _laughs(levels: int = 9) -> str:
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n"


def _mapping_laughs(levels: int = 7) -> str:
    lines = ["b0: &b0 {x: 1, y: 1, z: 1, w: 1, v: 1, u: 1, t: 1, s: 1, r: 1, q: 1}"]
    for i in range(1, levels):
        lines.append(f"b{i}: &b{i} {{" + ", ".join(f"k{j}: *b{i - 1}" for j in range(10)) + "}")
    return "\n".join(lines) + "\n"


def _nested(depth: int, open_: str = "[", close: str = "]") -> str:
    return "name: x\nz: " + open_ * depth + close * depth + "\n"


def _levels(n: int) -> str:
    return "[" + ", ".join(f"{0.001 * (i + 1):.3f}" for i in range(n)) + "]"


_STAIR = "      staircase:\n        method: staircase\n"
_PROCS = "".join(f"      p{i}: {{method: quest, start_guess: 0.1, start_sd: 0.1, gamma: 0.03, "
                 f"n_trials: 5, min_value: 0.01, max_value: 0.5}}\n" for i in range(17))

CASES: list[tuple[str, str | bytes, tuple[str, ...]]] = [
    # ---- the file itself: kind, size, encoding, YAML structure ----
    ("protocol-empty", "", ("empty",)),
    ("protocol-only-comments", "# nothing\n\n# here\n", ("empty",)),
    ("protocol-binary", b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe", ("not UTF-8",)),
    ("protocol-utf16", "name: x\n".encode("utf-16"), ("not UTF-8",)),
    ("protocol-nul-byte", "name: pa\x00per\n", ("control character",)),
    ("protocol-bell-char", paper("description: >", "description: \x07>"), ("control character",)),
    ("protocol-over-1-MiB", PAPER + "#" * (1 << 20) + "\n", ("1 MiB",)),
    ("protocol-unclosed-flow", "name: [x\n", ("not valid YAML",)),
    ("protocol-bad-escape", 'name: "\\q"\n', ("not valid YAML",)),
    ("protocol-tab-indent", "name: x\n\tparticipants: 3\n", ("tab",)),
    ("protocol-two-documents", "name: a\n---\nname: b\n", ("not valid YAML",)),
    ("protocol-undefined-alias", "name: *nope\n", ("not valid YAML",)),
    ("protocol-top-level-list", "- a\n- b\n", ("must be a mapping",)),
    ("protocol-top-level-scalar", "42\n", ("must be a mapping",)),
    ("protocol-billion-laughs", _laughs(), ("aliases are expanded",)),
    ("protocol-billion-laughs-mapping", _mapping_laughs(), ("aliases are expanded",)),
    ("protocol-recursive-alias", "name: &r [*r]\n", ("recursive",)),
    ("protocol-recursive-mapping-alias", "name: x\nconditions: &c {C0: *c}\n", ("recursive",)),
    ("protocol-recursive-merge", "name: x\nconditions: &c {<<: *c}\n", ("recursive",)),
    ("protocol-nested-40", _nested(40), ("nested more than 32",)),
    ("protocol-nested-5000", _nested(5000), ("nest",)),
    ("protocol-nested-5000-mappings", _nested(5000, "{a: ", "}"), ("nest",)),
    ("protocol-complex-key-list", "name: x\n? [a, b]\n: 1\n", ("plain text",)),
    ("protocol-complex-key-mapping", "name: x\n? {a: 1}\n: 1\n", ("plain text",)),
    ("protocol-integer-key", paper("conditions:\n", "conditions:\n  1: {catch: true}\n"),
     ("a key must be text",)),
    ("protocol-boolean-key", "name: x\nyes: 1\n", ("a key must be text",)),
    ("protocol-null-key", "name: x\n~: 1\n", ("a key must be text",)),
    ("protocol-duplicate-top-key", paper("seed: 2020\n", "seed: 2020\nseed: 3\n"),
     (f"duplicate key 'seed' (first at line {_SEED_LINE}, again at line {_SEED_LINE + 1})",)),
    ("protocol-duplicate-condition", paper("  C2: {bending_on: f2}", "  C2: {bending_on: f2}\n  C1: {}"),
     ("duplicate key 'C1'",)),
    ("protocol-duplicate-flow-key", paper("C0: {catch: true}", "C0: {catch: true, catch: false}"),
     ("duplicate key 'catch'",)),
    ("protocol-two-duplicates", paper("seed: 2020\n", "seed: 2020\nseed: 3\nname: again\n"),
     ("duplicate key 'seed'", "duplicate key 'name'")),
    ("protocol-python-tag", "name: !!python/object/apply:os.system [echo hacked]\n",
     ("unsupported tag",)),
    ("protocol-python-name-tag", "name: !!python/name:os.system ''\n", ("tag",)),
    ("protocol-local-tag", "name: !secret paper\n", ("tag",)),
    ("protocol-set-tag", paper("practice: [C1, C2, C0]", "practice: !!set {C1, C2}"),
     ("unsupported tag",)),
    ("protocol-omap-tag", paper("practice: [C1, C2, C0]", "practice: !!omap [{C1: 1}]"),
     ("unsupported tag",)),
    ("protocol-bad-int-tag", paper("seed: 2020", "seed: !!int abc"), ("cannot read the value",)),
    ("protocol-bad-float-tag", paper("seed: 2020", "seed: !!float abc"), ("cannot read the value",)),
    ("protocol-bad-timestamp-tag", paper("seed: 2020", "seed: !!timestamp nope"),
     ("cannot read the value",)),
    ("protocol-5000-digit-int", paper("seed: 2020", "seed: 1" + "0" * 5000), ("cannot read the value",)),
    ("protocol-merge-scalar", paper("C0: {catch: true}", "C0: {<<: 5}"), ("merge",)),
    ("protocol-huge-description", paper("description: >", "description: " + "x" * 20_000 + "\nxdescription: >"),
     ("at most 10000 characters", "unknown key 'xdescription'")),
    # ---- NaN and infinities, in every kind of field ----
    ("protocol-nan-f1", paper("f1_n: 0.4 ", "f1_n: .nan "), ("stimulus.f1_n: Input should be a finite number",)),
    ("protocol-inf-f2", paper("f2_n: 0.7 ", "f2_n: .inf "), ("stimulus.f2_n: Input should be a finite number",)),
    ("protocol-minus-inf-u", paper("u_b_m_s: 0.3 ", "u_b_m_s: -.inf "), ("finite number",)),
    ("protocol-nan-phase", paper("ellipse_phase_deg: 90", "ellipse_phase_deg: .nan"), ("finite number",)),
    ("protocol-nan-condition-phase",
     paper("C2: {bending_on: f2}", "C2: {bending_on: f2, ellipse_phase_deg: .NaN}"),
     ("conditions.C2.ellipse_phase_deg: Input should be a finite number",)),
    ("protocol-inf-voltage", paper("voltage_limit_v: 150", "voltage_limit_v: .inf"), ("finite number",)),
    ("protocol-nan-response-time", paper("response_time_s: 0.002", "response_time_s: .nan"),
     ("finite number",)),
    ("protocol-nan-drive", paper("drive_frequency_hz: 34200", "drive_frequency_hz: .nan"),
     ("finite number",)),
    ("protocol-overflow-float", paper("f1_n: 0.4 ", "f1_n: 1.0e400 "), ("finite number",)),
    ("protocol-nan-finger", paper("fidelity: averaged", "fidelity: averaged\n  finger: {force_exponent: .nan}"),
     ("device.finger.force_exponent: Input should be a finite number",)),
    ("protocol-nan-press", paper("\nreference:", "\npress: {peak_force_median_n: .nan}\nreference:"),
     ("press.peak_force_median_n: Input should be a finite number",)),
    ("protocol-nan-population", paper("population: paper ", "population: {threshold_log_sd: .nan} "),
     ("'threshold_log_sd' must be a finite number",)),
    ("protocol-inf-population", paper("population: paper ", "population: {threshold_log_sd: .inf} "),
     ("'threshold_log_sd' must be a finite number",)),
    ("protocol-nan-level", threshold("0.4]", ".nan]"), ("levels.5: Input should be a finite number",)),
    ("protocol-nan-procedure", staircase("start: 0.3", "start: .nan"),
     ("procedures.staircase: 'start' must be finite",)),
    ("protocol-nan-reference", paper("median_pct: 30", "median_pct: .nan"), ("finite number",)),
    # ---- sizes ----
    ("protocol-billion-repetitions", paper("repetitions: 10", "repetitions: 1000000000"),
     ("less than or equal to 1000",)),
    ("protocol-100k-participants", paper("count: 10\n", "count: 100000\n"), ("less than or equal to 1000",)),
    ("protocol-study-too-large", paper("count: 10\n", "count: 1000\n").replace("repetitions: 10", "repetitions: 100"),
     ("a study may have",)),
    ("protocol-trials-per-participant",
     threshold("levels: [0.05, 0.1, 0.15, 0.2, 0.3, 0.4]", f"levels: {_levels(100)}").replace(
         "repetitions: 10", "repetitions: 1000"), ("trials per participant",)),
    ("protocol-101-levels", threshold("levels: [0.05, 0.1, 0.15, 0.2, 0.3, 0.4]", f"levels: {_levels(101)}"),
     ("at most 100 items",)),
    ("protocol-one-level", threshold("levels: [0.05, 0.1, 0.15, 0.2, 0.3, 0.4]", "levels: [0.1]"),
     ("at least 2 items",)),
    ("protocol-101-practice", paper("practice: [C1, C2, C0]", "practice: [" + ", ".join(["C1"] * 101) + "]"),
     ("at most 100 items",)),
    ("protocol-17-procedures", staircase("      staircase:\n", _PROCS + "      staircase:\n"),
     ("at most 16 items",)),
    ("protocol-seed-too-large", paper("seed: 2020", f"seed: {2**64}"), ("less than or equal to",)),
    # the one seed range: run refuses [2^63, 2^64), so validate does
    ("protocol-seed-2-63", paper("seed: 2020", f"seed: {2**63}"),
     (f"less than or equal to {2**63 - 1}",)),
    # YAML 1.1 reads these otherwise than YAML 1.2 (and every other reader of the file)
    ("protocol-seed-leading-zero", paper("seed: 2020", "seed: 017"),
     ("ambiguous number '017': YAML 1.1 reads it as 15, YAML 1.2 as 17",)),
    ("protocol-seed-sexagesimal", paper("seed: 2020", "seed: 1:30"),
     ("ambiguous number '1:30': YAML 1.1 reads it as 90",)),
    ("protocol-f1-sexagesimal-float", paper("f1_n: 0.4 ", "f1_n: 1:0.4 "),
     ("ambiguous number '1:0.4'",)),
    ("protocol-repetitions-underscore", paper("repetitions: 10", "repetitions: 1_0"),
     ("ambiguous number '1_0'",)),
    ("protocol-negative-seed", paper("seed: 2020", "seed: -1"), ("greater than or equal to 0",)),
    ("protocol-float-seed", paper("seed: 2020", "seed: .nan"), ("valid integer",)),
    # ---- types ----
    ("protocol-boolean-repetitions", paper("repetitions: 10", "repetitions: true"), ("valid integer",)),
    ("protocol-fractional-repetitions", paper("repetitions: 10", "repetitions: 2.5"), ("valid integer",)),
    ("protocol-quoted-number", paper("f1_n: 0.4 ", "f1_n: '0.4' "), ("valid number",)),
    ("protocol-boolean-number", paper("f1_n: 0.4 ", "f1_n: yes "), ("valid number",)),
    ("protocol-list-number", paper("f1_n: 0.4 ", "f1_n: [0.4] "), ("valid number",)),
    ("protocol-integer-flag", paper("decoupling: false", "decoupling: 0"), ("valid boolean",)),
    ("protocol-population-number", paper("population: paper ", "population: 5 "),
     ("must be 'paper', a population file",)),
    # ---- nonsense values ----
    ("protocol-voltage-1e12", paper("voltage_limit_v: 150", "voltage_limit_v: 1e12"),
     ("less than or equal to 1000",)),
    ("protocol-response-time-1e-12", paper("response_time_s: 0.002", "response_time_s: 1e-12"),
     ("greater than or equal to 0.0002",)),
    ("protocol-f1-150", paper("f1_n: 0.4 ", "f1_n: 150 "), ("less than or equal to 100",)),
    ("protocol-f2-below-f1", paper("f2_n: 0.7 ", "f2_n: 0.3 "),
     ("'f2_n' must be greater than 'f1_n' (got f1_n=0.4, f2_n=0.3)",)),
    ("protocol-release-above-f1", paper("release_n: 0.2 ", "release_n: 0.5 "), ("'release_n' must be in [0, f1_n)",)),
    ("protocol-negative-finger", paper("fidelity: averaged", "fidelity: averaged\n  finger: {bending_damping_n_s_m_at_1n: -1}"),
     ("greater than or equal to 0",)),
    ("protocol-negative-press", paper("\nreference:", "\npress: {hold_median_s: -1}\nreference:"),
     ("press.hold_median_s",)),
    ("protocol-population-out-of-range", paper("population: paper ", "population: {threshold_log_sd: 50} "),
     ("'threshold_log_sd' must be in [0, 3]",)),
    ("protocol-population-unknown-key", paper("population: paper ", "population: {treshold_median_n: 0.03} "),
     ("did you mean 'threshold_median_n'",)),
    ("protocol-unknown-key", paper("repetitions: 10", "repetitons: 10"), ("did you mean 'repetitions'",)),
    ("protocol-bad-order", paper("order: random ", "order: shuffled "), ("Input should be",)),
    ("protocol-practice-unknown", paper("practice: [C1, C2, C0]", "practice: [C3]"), ("names no condition",)),
    ("protocol-parametric-and-adaptive",
     threshold("  parametric:", "  adaptive: {condition: C1, parameter: u_b_m_s, procedures: "
                                "{s: {method: staircase}}}\n  parametric:"), ("exclude each other",)),
    # ---- names ----
    ("protocol-name-300-chars", paper("name: paper", "name: " + "a" * 300), ("the protocol name must be",)),
    ("protocol-name-with-dot", paper("name: paper", "name: pa.per"), ("the protocol name must be",)),
    ("protocol-name-path", paper("name: paper", "name: ../../x"), ("the protocol name must be",)),
    ("protocol-name-empty", paper("name: paper", "name: ''"), ("the protocol name must be",)),
    ("protocol-name-missing", paper("name: paper\n", ""), ("Field required",)),
    ("protocol-ids-empty", paper("count: 10\n", "ids: []\n"), ("at least 1 item",)),
    ("protocol-id-absolute-path", paper("count: 10\n", "ids: [/abs/P01]\n"), ("a participant id must be",)),
    ("protocol-id-escape", paper("count: 10\n", "ids: [../../ESCAPED]\n"), ("a participant id must be",)),
    ("protocol-id-dot", paper("count: 10\n", "ids: [P.01]\n"), ("a participant id must be",)),
    ("protocol-id-space", paper("count: 10\n", "ids: ['P 01']\n"), ("a participant id must be",)),
    ("protocol-id-33-chars", paper("count: 10\n", f"ids: [{'P' * 33}]\n"), ("a participant id must be",)),
    ("protocol-id-integer", paper("count: 10\n", "ids: [1, 2]\n"), ("valid string", "valid string")),
    ("protocol-ids-duplicate", paper("count: 10\n", "ids: [P01, P02, P01]\n"), ("must be unique",)),
    ("protocol-ids-count-mismatch", paper("count: 10\n", "count: 3\n  ids: [P01, P02]\n"), ("differ",)),
    ("protocol-three-bad-ids", paper("count: 10\n", "ids: [/abs/P01, ../../ESCAPED, a.b]\n"),
     ("participant id", "participant id", "participant id")),
    ("protocol-condition-dot", paper("C2: {bending_on: f2}", "C.2: {bending_on: f2}"),
     ("a condition name must be", "names no condition")),
    ("protocol-condition-at", paper("C0: {catch: true}", "C@0: {catch: true}").replace("C0]", "C1]"),
     ("a condition name must be",)),
    ("protocol-condition-dash-first", paper("C0: {catch: true}", "-C0: {catch: true}").replace("C0]", "C1]"),
     ("a condition name must be",)),
    ("protocol-no-conditions", "name: x\nparticipants: {count: 5}\nconditions: {}\n", ("at least 1 item",)),
    ("protocol-procedure-name", staircase("      quest:\n", "      qu.est:\n"), ("a procedure name must be",)),
    # ---- designs that validate but cannot run ----
    ("protocol-max-run-one-condition", MINIMAL.replace("  C1: {bending_on: f1, longitudinal_on: f1, "
                                                       "invert_bending_at: f2}\n", "")
     + "design: {repetitions: 10, order: fullRandom, max_run: 3}\n", ("max_run: cannot hold",)),
    ("protocol-max-run-sequential", MINIMAL.replace("  C0: {catch: true}\n", "")
     + "design: {repetitions: 4, order: sequential, max_run: 2}\n", ("max_run: cannot hold",)),
    ("protocol-max-run-zero", paper("order: random ", "max_run: 0\n  order: random "),
     ("greater than or equal to 1",)),
    ("protocol-negative-level", threshold("levels: [0.05,", "levels: [-0.05,"), ("must be in [0, 10] m/s",)),
    ("protocol-duplicate-levels", threshold("0.1, 0.15", "0.1, 0.1"), ("levels must differ",)),
    ("protocol-levels-same-name", threshold("0.1, 0.15", "0.1, 0.1000001"), ("levels must differ",)),
    ("protocol-level-out-of-band",
     threshold("parameter: u_b_m_s", "parameter: drive_frequency_hz").replace(
         "[0.05, 0.1, 0.15, 0.2, 0.3, 0.4]", "[34200, 50000]"), ("outside the plate's band",)),
    ("protocol-level-needs-voltage", threshold("0.4]", "5.0]"), ("levels.5: needs",)),
    ("protocol-catch-every-1", staircase("interleave: random\n", "interleave: random\n    "
                                         "catch_condition: C0\n    catch_every: 1\n").replace(
        "  catch: {rate: 0.2, min_gap: 2}", ""), ("greater than or equal to 2",)),
    ("protocol-catch-rate-periodic", staircase("catch: {rate: 0.2,", "catch: {rate: 0.34,"),
     ("below 1 / (min_gap + 1)",)),
    ("protocol-catch-not-a-catch-condition", staircase("min_gap: 2}", "min_gap: 2, condition: C1}"),
     ("must be a catch condition",)),
    ("protocol-2ifc-without-reference", paper("seed: 2020", "seed: 2020\nresponse: 2ifc").replace(
        "C0: {catch: true}", "C0: {}"), ("needs 'reference'",)),
    ("protocol-blocks-unknown", paper("practice: [C1, C2, C0]", "practice: [C1, C2, C0]\n  "
                                      "blocks: {A: [C1, C9], B: [C2, C0]}"), ("names no condition",)),
    ("protocol-confidence-scale", paper("seed: 2020", "seed: 2020\nresponse: {confidence: 4-1}"),
     ("LOW-HIGH",)),
    ("protocol-staircase-no-cap", staircase("        max_trials: 80\n", ""), ("needs 'max_trials'",)),
    ("protocol-quest-billion-trials", staircase("n_trials: 40", "n_trials: 1000000000"),
     ("must be <= 10000",)),
    ("protocol-staircase-no-min", staircase("        min_value: 0.005\n        max_value: 0.5\n        n_reversals",
                                            "        max_value: 0.5\n        n_reversals"),
     ("needs 'min_value'",)),
    ("protocol-staircase-negative-min",
     staircase("        min_value: 0.005\n        max_value: 0.5\n        n_reversals",
               "        min_value: -0.1\n        max_value: 0.5\n        n_reversals"), ("must be in [0, 10] m/s",)),
    ("protocol-quest-huge-grid", staircase("grain: 0.005", "grain: 0.0000001"), ("grid points",)),
    ("protocol-staircase-max-needs-voltage",
     staircase("        min_value: 0.005\n        max_value: 0.5\n        n_reversals",
               "        min_value: 0.005\n        max_value: 5.0\n        n_reversals"), ("max_value: needs",)),
    ("protocol-gap-staircase-at-zero",
     staircase("parameter: u_b_m_s", "parameter: f2_minus_f1_n").replace(
         "        min_value: 0.005\n        max_value: 0.5\n        n_reversals",
         "        min_value: 0.0\n        max_value: 0.5\n        n_reversals"), ("(0, 100] N",)),
    # ---- files a protocol names ----
    ("protocol-plate-missing", paper("drive_frequency_hz: 34200", "plate: nowhere.yaml\n  drive_frequency_hz: 34200"),
     ("no such file",)),
    ("protocol-plate-directory", paper("drive_frequency_hz: 34200", "plate: .\n  drive_frequency_hz: 34200"),
     ("is a directory",)),
    ("protocol-plate-device", paper("drive_frequency_hz: 34200", "plate: /dev/zero\n  drive_frequency_hz: 34200"),
     ("not a regular file",)),
    ("protocol-population-device", paper("population: paper ", "population: /dev/null "), ("not a regular file",)),
    ("protocol-population-stdin", paper("population: paper ", "population: /dev/stdin "), ("not a regular file",)),
    # ---- plate files (load_plate) ----
    ("plate-binary", b"\x00\x01\xff\xfe\x89PNG\r\n", ("not UTF-8",)),
    ("plate-empty", "", ("empty",)),
    ("plate-list", "[1, 2]\n", ("must be a mapping",)),
    ("plate-mixed-keys", PLATE + "1: 2\n", ("a key must be text",)),
    ("plate-nan", plate("resonance_hz: 34100", "resonance_hz: .nan"), ("'resonance_hz' must be a finite number",)),
    ("plate-inf", plate("gain_m_s_per_v: 0.04}", "gain_m_s_per_v: .inf}"), ("must be a finite number",)),
    ("plate-huge-int", plate("resonance_hz: 34100", f"resonance_hz: {10**400}"), ("finite number",)),
    ("plate-bool", plate("resonance_hz: 34100", "resonance_hz: true"), ("must be a number",)),
    ("plate-quoted", plate("resonance_hz: 34100", "resonance_hz: '34100'"), ("must be a number",)),
    ("plate-list-value", plate("resonance_hz: 34100", "resonance_hz: [34100]"), ("must be a number",)),
    ("plate-missing-mode", PLATE.splitlines()[0] + "\n", ("missing mode 'longitudinal'",)),
    ("plate-unknown-key", plate("gain_m_s_per_v: 0.04667", "gain: 0.04667"), ("missing",)),
    ("plate-negative", plate("bandwidth_rad_s: 440", "bandwidth_rad_s: -440"), ("positive finite",)),
    ("plate-low-q", plate("bandwidth_rad_s: 440", "bandwidth_rad_s: 40000"), ("Q > 10",)),
    ("plate-duplicate-key", PLATE + PLATE.splitlines()[0] + "\n", ("duplicate key 'bending'",)),
    ("plate-billion-laughs", _laughs(), ("aliases are expanded",)),
    ("plate-recursive", "bending: &b [*b]\n", ("recursive",)),
    ("plate-nested-5000", _nested(5000), ("nest",)),
    ("plate-over-1-MiB", PLATE + "#" * (1 << 20) + "\n", ("1 MiB",)),
    ("plate-python-tag", "bending: !!python/object/apply:os.system [ls]\n", ("unsupported tag",)),
    # ---- population files (load_population) ----
    ("population-binary", b"\xff\xd8\xff\xe0JFIF\x00", ("not UTF-8",)),
    ("population-empty", "# no population\n", ("empty",)),
    ("population-list", "- 1\n", ("must be a mapping",)),
    ("population-nan", population_value("threshold_log_sd", ".nan"),
     ("'threshold_log_sd' must be a finite number",)),
    ("population-inf", population_value("threshold_log_sd", ".inf"),
     ("'threshold_log_sd' must be a finite number",)),
    ("population-nan-mean", population_value("false_alarm_mean", ".nan"),
     ("finite number",)),
    ("population-inf-press", population("peak_force_median_n: 1.5", "peak_force_median_n: .inf"),
     ("press: 'peak_force_median_n' must be a finite number",)),
    ("population-bool", population("width_log_sd: 0.2", "width_log_sd: false"), ("must be a number",)),
    ("population-text", population("width_log_sd: 0.2", "width_log_sd: wide"), ("must be a number",)),
    ("population-unknown-key", population("width_log_sd: 0.2", "width_logsd: 0.2"),
     ("did you mean 'width_log_sd'",)),
    ("population-press-scalar", POPULATION.split("press:")[0] + "press: 3\n", ("'press' must be a mapping",)),
    ("population-out-of-range", population_value("threshold_log_sd", "50"),
     ("must be in [0, 3]",)),
    ("population-sigma-out-of-range", population("hold_within_sigma: 0.25", "hold_within_sigma: 100"),
     ("must be in [0, 2]",)),
    ("population-duplicate-key", POPULATION + "width_log_sd: 0.3\n", ("duplicate key 'width_log_sd'",)),
    ("population-mixed-keys", POPULATION + "1: 2\n", ("a key must be text",)),
    ("population-billion-laughs", _laughs(), ("aliases are expanded",)),
]
