"""The files of an identification: the plate file, identification.json and the Fig. 5 PNGs.

The plate file is what ``psychoclick control --plate`` tunes from. Its name says the
verdict: ``identified.yaml`` only for a reliable result, ``identified.UNRELIABLE.yaml``
otherwise, so an unreliable estimate is never picked up under the trusted name.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from psychoclick.errors import IdentificationError
from psychoclick.physics.identification.procedure import PlateIdentification
from psychoclick.physics.plate import save_plate

PLATE_FILE = "identified.yaml"
UNRELIABLE_PLATE_FILE = "identified.UNRELIABLE.yaml"
JSON_FILE = "identification.json"


def figure_file(mode_name: str) -> str:
    """The Fig. 5 PNG of one mode ("bending" or "longitudinal")."""
    return f"identification_{mode_name}.png"


def write_outputs(result: PlateIdentification, out: str | Path, *,
                  measured_plate: str = "paper default") -> dict[str, Path]:
    """identification.json, one Fig. 5 PNG per mode, and the plate file.

    The plate file is ``identified.yaml`` when the result is reliable and
    ``identified.UNRELIABLE.yaml`` when not (and only when its estimates make a valid plate);
    the other name, left by an earlier run in ``out``, is removed so the directory never
    holds a plate file that contradicts its identification.json.
    """
    # matplotlib only when figures are drawn: importing the package stays light
    from psychoclick.physics.identification.figures import plot_circle_fit

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    good, bad = out / PLATE_FILE, out / UNRELIABLE_PLATE_FILE
    for stale in (bad, good):
        stale.unlink(missing_ok=True)
    plate_file = None
    try:
        plate = result.to_plate(allow_unreliable=True)
    except IdentificationError:
        plate = None
    if plate is not None:
        target = good if result.reliable else bad
        paths["plate"] = save_plate(plate, target)
        plate_file = target.name
    for m in result.modes:
        paths[m.name] = plot_circle_fit(m, out / figure_file(m.name))
    doc = {"command": "identify", "psychoclick_version": __import__("psychoclick").__version__,
           "measured_plate": measured_plate, "plate_file": plate_file, **result.to_dict()}
    paths["json"] = out / JSON_FILE
    paths["json"].write_text(json.dumps(_finite(doc), indent=2, allow_nan=False) + "\n")
    return paths


def _finite(obj):
    """The document with NaN/inf (e.g. the std of a failed fit) as null: strict JSON."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
