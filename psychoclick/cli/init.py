"""``psychoclick init``: start a new study from a commented protocol template.

The templates are package data (``psychoclick/experiment/templates/<design>.yaml``): each is
a valid protocol whose comments give every field's meaning, unit and allowed range, as a
template a lab copies. ``init`` writes one with the study's name (and its own file name in
the header comments) filled in, and changes nothing else, so the file validates as the
template does (tests/cli/test_init.py).
"""

from __future__ import annotations

import argparse
import os
import re
import tempfile
from pathlib import Path

from psychoclick.errors import ParameterError

HELP = "write a commented protocol to start a new study (paper, constant-stimuli or staircase design)"
EXAMPLES = """examples:
  psychoclick init my_study --out my_study.yaml
  psychoclick init ub_threshold --design constant-stimuli --out ub_threshold.yaml --force
"""

#: the templates, by design name (files psychoclick/experiment/templates/<design>.yaml)
DESIGNS = ("paper", "constant-stimuli", "staircase")
TEMPLATE_DIR = Path(__file__).resolve().parents[1] / "experiment" / "templates"
#: where a template names its study and its own file
NAME_LINE = re.compile(r"^name: NAME(?= |$)", flags=re.M)
FILE_PLACEHOLDER = "THIS_FILE"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", metavar="NAME",
                        help="the study's name (the protocol's name: 1 to 32 letters, digits, "
                             "'_' or '-', starting with a letter or digit)")
    parser.add_argument("--design", choices=DESIGNS, default="paper",
                        help="paper: conditions C0/C1/C2 repeated in random order, as the "
                             "paper's study; constant-stimuli: a threshold from fixed levels; "
                             "staircase: a threshold from an adaptive staircase "
                             "(default: %(default)s)")
    parser.add_argument("--out", type=Path, metavar="FILE",
                        help="the protocol file to write (default: NAME.yaml in the current "
                             "directory)")
    parser.add_argument("--force", action="store_true",
                        help="overwrite FILE if it exists (default: refuse)")


def template(design: str) -> str:
    """The text of the ``design`` template."""
    if design not in DESIGNS:
        raise ParameterError(f"--design: must be one of {', '.join(DESIGNS)} (got {design!r})")
    return (TEMPLATE_DIR / f"{design}.yaml").read_text(encoding="utf-8")


def protocol_text(name: str, design: str, file_name: str) -> str:
    """The ``design`` template for the study ``name`` written to ``file_name``."""
    from psychoclick.names import identifier_problem

    problem = identifier_problem("NAME (the protocol name)", name)
    if problem is not None:
        raise ParameterError(f"{problem} (got {name!r})")
    text, n = NAME_LINE.subn(f"name: {name}", template(design))
    if n != 1:  # a template's contract (tested); never write a file without the name
        raise AssertionError(f"template {design}: {n} 'name: NAME' lines, expected 1")
    return text.replace(FILE_PLACEHOLDER, file_name)


def write_new(path: Path, text: str, *, force: bool) -> None:
    """Write ``text`` to ``path``: never over an existing file unless ``force`` (then
    atomically: a reader sees the old file or the new one)."""
    if path.is_dir():
        raise ParameterError(f"--out {path}: is a directory; give a file name")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if not force:
            try:
                with open(path, "x", encoding="utf-8") as fh:  # "x": fails if it exists
                    fh.write(text)
            except FileExistsError:
                raise ParameterError(f"--out {path}: exists; give --force to overwrite it") from None
            return
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(text)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError as exc:  # a parent that is a file, no permission, a full disk
        raise ParameterError(f"--out {path}: cannot write it ({exc.strerror or exc})") from None


def run(args: argparse.Namespace) -> int:
    out = args.out if args.out is not None else Path(f"{args.name}.yaml")
    write_new(out, protocol_text(args.name, args.design, str(out)), force=args.force)
    print(f"wrote {out} ({args.design} design). Next: psychoclick validate {out}; "
          f"psychoclick run {out}")
    return 0
