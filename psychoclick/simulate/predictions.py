"""The model's prediction for each shipped protocol, which the report places a session in.

    python -m psychoclick.simulate.predictions            # every shipped protocol
    python -m psychoclick.simulate.predictions --protocol FILE --out DIR   # one of your own

For a protocol with a fixed trial list, N replications of its whole study
(:func:`psychoclick.simulate.replicate.replicate`: new participants from its population,
pressing through the simulated device, answering by the participant model, as a session does)
give per replication Table 1's median, std and mean success rate of every condition. They are
written, every replication's value kept, as ``<name>.json`` in the format
:mod:`analysis.prediction` reads, with the protocol's design fingerprint (the resolved
protocol a session writes as its protocol.yaml, without seed, description and reference;
:func:`psychoclick.record.protocol.design_fingerprint`), so that ``psychoclick report`` shows a
session's Table 1 among them exactly when the session ran that protocol.

Replication r depends only on ``replicate_seed(SEED, r)``: the files are reproducible, and
``tests/simulate/test_predictions.py`` recomputes the first replications of each and checks the
fingerprints against the shipped protocols. A change of the device, the participant model or
a shipped protocol changes them: the test then fails and names this command to rerun. An
adaptive protocol (its levels depend on the answers) has none.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from psychoclick import __version__

ROOT = Path(__file__).resolve().parents[2]
#: where the shipped predictions live (package data, next to the population they come from)
PREDICTIONS_DIR = Path(__file__).resolve().parents[1] / "participant" / "data" / "predictions"
#: the shipped protocols with a fixed trial list, relative to the repository
SHIPPED = (
    "protocols/paper.yaml",
    "protocols/paper_psychoclick_controller.yaml",
    "protocols/ub_threshold.yaml",
)
REPLICATES = 1000
SEED = 0
COMMAND = "python -m psychoclick.simulate.predictions"
#: decimals kept of each replication's statistic (success %): far below what Table 1 shows,
#: and it keeps the files small
DECIMALS = 6


def fingerprint(resolved) -> str:
    """The design fingerprint of a resolved protocol: that of the protocol.yaml a session of
    it writes (:meth:`ResolvedProtocol.to_yaml`), seed aside, read as the report reads a
    session's (:mod:`psychoclick.record.protocol`)."""
    from psychoclick.record.protocol import design_fingerprint, parse_protocol

    text = resolved.to_yaml(seed=resolved.model.seed)
    return design_fingerprint(parse_protocol(text.encode("utf-8"), where="protocol.yaml").document)


def predict(protocol: Path | str, *, replicates: int = REPLICATES, seed: int = SEED,
            executor=None, workers: int = 2, progress=None) -> dict:
    """The prediction document of ``protocol`` (the JSON :mod:`analysis.prediction` reads)."""
    from analysis.prediction import SCHEMA, STATISTICS
    from psychoclick.errors import ParameterError
    from psychoclick.experiment.protocol import load_protocol
    from psychoclick.simulate.replicate import column, replicate

    resolved = load_protocol(protocol)
    study = resolved.study()
    if study.adaptive is not None:
        raise ParameterError(f"{protocol}: an adaptive protocol has no Table 1 to predict")
    result = replicate(study, replicates, seed, executor=executor, workers=workers,
                       progress=progress)
    statistics = {
        condition: {
            statistic: [round(float(v), DECIMALS)
                        for v in result.table[column(condition, statistic.removesuffix("_pct"))]]
            for statistic in STATISTICS
        }
        for condition in study.conditions
    }
    return {
        "schema": SCHEMA,
        "protocol": study.name,
        "protocol_file": _shown(Path(protocol)),
        "fingerprint": fingerprint(resolved),
        "replicates": replicates,
        "participants": len(study.participant_ids),
        "seed": seed,
        "command": COMMAND,
        "generated_with": f"psychoclick {__version__}",
        "description": (
            f"{replicates} simulated replications of the study of {_shown(Path(protocol))} "
            f"(replication r from replicate_seed({seed}, r)): per condition, Table 1's median, "
            f"std (ddof = 1) and mean success rate (%) across its {len(study.participant_ids)} "
            f"participants"
        ),
        "statistics": statistics,
    }


def _shown(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def write(document: dict, out_dir: Path) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{document['protocol']}.json"
    path.write_text(json.dumps(document, separators=(",", ":")) + "\n", encoding="utf-8")
    return path


def shipped_files() -> list[Path]:
    """The shipped prediction files (``psychoclick report`` reads them)."""
    return sorted(PREDICTIONS_DIR.glob("*.json"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m psychoclick.simulate.predictions",
        description="Write the participant model's prediction of Table 1 for the shipped "
                    "protocols (or --protocol), which psychoclick report places a session in.")
    parser.add_argument("--protocol", action="append", metavar="FILE",
                        help="a protocol with a fixed trial list (repeatable; default: the "
                             "shipped ones)")
    parser.add_argument("--replicates", type=int, default=REPLICATES, metavar="N",
                        help=f"replications per protocol (default: {REPLICATES})")
    parser.add_argument("--seed", type=int, default=SEED, metavar="S",
                        help=f"master seed (default: {SEED})")
    parser.add_argument("--workers", type=int, default=2, metavar="N",
                        help="worker processes (default: 2)")
    parser.add_argument("--out", type=Path, default=PREDICTIONS_DIR, metavar="DIR",
                        help="output directory (default: the shipped predictions, "
                             "psychoclick/participant/data/predictions)")
    args = parser.parse_args(argv)
    from psychoclick.progress import progress_bar

    for protocol in args.protocol or [ROOT / p for p in SHIPPED]:
        with progress_bar(f"{Path(protocol).name}", total=args.replicates) as advance:
            document = predict(protocol, replicates=args.replicates, seed=args.seed,
                               workers=args.workers, progress=advance)
        print(f"wrote {write(document, args.out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
