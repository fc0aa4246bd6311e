"""Where simulated participants come from: the population (log-normal thresholds and widths,
Beta false-alarm and lapse rates, the press model), its file format, and the paper's
calibration (``psychoclick/participant/data/population_paper.yaml``, fitted by
``psychoclick calibrate`` on Table 1). The answer model itself is
:mod:`psychoclick.participant.model`.

Light to import (numpy and yaml; scipy only when participants are drawn), so that
``psychoclick validate`` stays quick.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # numpy loads where it is used: `psychoclick validate` needs none
    import numpy as np

from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import yaml

from psychoclick.device.press_model import PressModel
from psychoclick.errors import ParameterError, require
from psychoclick.participant.model import Participant

DATA_DIR = Path(__file__).parent / "data"
PAPER_POPULATION_FILE = DATA_DIR / "population_paper.yaml"


@dataclass(frozen=True, kw_only=True)
class Population:
    """Where participants come from. Log-normal threshold and width, Beta rates."""

    threshold_median_n: float = 0.034
    threshold_log_sd: float = 0.40
    width_median: float = 0.50
    width_log_sd: float = 0.20
    false_alarm_mean: float = 0.03
    false_alarm_concentration: float = 8.0
    lapse_mean: float = 0.03
    lapse_concentration: float = 8.0
    integration_time_s: float = 0.010
    press: PressModel = field(default_factory=PressModel)

    def __post_init__(self) -> None:
        for f in ("threshold_median_n", "width_median", "integration_time_s",
                  "false_alarm_concentration", "lapse_concentration"):
            require(getattr(self, f) > 0, f"'{f}' must be > 0 (got {f}={getattr(self, f)})")
        for f in ("threshold_log_sd", "width_log_sd"):
            require(getattr(self, f) >= 0, f"'{f}' must be >= 0 (got {f}={getattr(self, f)})")
        for f in ("false_alarm_mean", "lapse_mean"):
            require(0 < getattr(self, f) < 0.5, f"'{f}' must be in (0, 0.5) (got {f}={getattr(self, f)})")

    def parameters_from_normals(self, z: np.ndarray
                                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(threshold_n, width, false_alarm, lapse) from standard normals ``z`` (..., 4):
        log-normal threshold and width, Beta false-alarm and lapse rates by inverse CDF of
        Phi(z). The one mapping, for drawn participants and for the calibration's common
        random numbers (any leading shape)."""
        import numpy as np
        from scipy.special import betaincinv, ndtr

        u = ndtr(z[..., 2:4])
        thr = self.threshold_median_n * np.exp(self.threshold_log_sd * z[..., 0])
        wid = self.width_median * np.exp(self.width_log_sd * z[..., 1])
        fa = betaincinv(self.false_alarm_mean * self.false_alarm_concentration,
                        (1 - self.false_alarm_mean) * self.false_alarm_concentration, u[..., 0])
        la = betaincinv(self.lapse_mean * self.lapse_concentration,
                        (1 - self.lapse_mean) * self.lapse_concentration, u[..., 1])
        return thr, wid, fa, la

    def draw_from_normals(self, ids: list[str], z: np.ndarray, press_rngs) -> list[Participant]:
        """Participants from standard normals z (n, 4) (common random numbers for the
        calibration) and one generator per participant for the typical press."""
        thr, wid, fa, la = self.parameters_from_normals(z)
        return [Participant(id=pid, threshold_n=float(thr[i]), width=float(wid[i]),
                            false_alarm=float(fa[i]), lapse=float(la[i]),
                            integration_time_s=self.integration_time_s,
                            press=self.press.participant_typical(press_rngs[i]))
                for i, pid in enumerate(ids)]

    def draw(self, ids: list[str], seqs: list[np.random.SeedSequence]) -> list[Participant]:
        """Participants from their own seed streams, one SeedSequence each, so adding
        participants never changes the others (see :mod:`psychoclick.experiment.study`)."""
        import numpy as np

        rngs = [np.random.default_rng(s) for s in seqs]
        z = np.array([r.standard_normal(4) for r in rngs]).reshape(len(ids), 4)
        return self.draw_from_normals(ids, z, rngs)

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "press"}
        d["press"] = asdict(self.press)
        return d


_POP_KEYS = {f.name for f in fields(Population)}
_PRESS_KEYS = {f.name for f in fields(PressModel)}


def _check_keys(data: dict, known: set[str], what: str, source: str) -> None:
    """Unknown keys are an error naming each, with the closest known key."""
    import difflib

    unknown = sorted(map(str, set(data) - known))
    if unknown:
        hints = [f"{k!r} (did you mean {m[0]!r}?)" if (m := difflib.get_close_matches(k, known, 1))
                 else repr(k) for k in unknown]
        raise ParameterError(f"{source}: unknown {what} key(s) {', '.join(hints)}")


def population_from_dict(data: object, *, source: str = "<dict>") -> Population:
    if not isinstance(data, dict):
        raise ParameterError(f"{source}: a population must be a mapping (got {type(data).__name__})")
    _check_keys(data, _POP_KEYS, "population", source)
    kw = dict(data)
    if "press" in kw:
        press = kw.pop("press")
        if not isinstance(press, dict):
            raise ParameterError(f"{source}: 'press' must be a mapping (got {press!r})")
        _check_keys(press, _PRESS_KEYS, "press", source)
        try:
            kw["press"] = PressModel(**press)
        except (TypeError, ParameterError) as exc:
            raise ParameterError(f"{source}: press: {exc}") from exc
    try:
        return Population(**kw)
    except (TypeError, ParameterError) as exc:
        raise ParameterError(f"{source}: {exc}") from exc


def load_population(path: str | Path) -> Population:
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ParameterError(f"{path}: cannot read population file ({exc.strerror})") from exc
    except yaml.YAMLError as exc:
        raise ParameterError(f"{path}: not valid YAML ({exc})") from exc
    return population_from_dict(data, source=str(path))


def save_population(pop: Population, path: str | Path, *, header: str = "") -> Path:
    path = Path(path)
    text = "".join(f"# {line}\n" for line in header.splitlines()) if header else ""
    text += yaml.safe_dump(pop.to_dict(), sort_keys=False)
    path.write_text(text)
    return path


def paper_population() -> Population:
    """The default population: the calibration on Table 1 if present, else the defaults."""
    if PAPER_POPULATION_FILE.exists():
        return load_population(PAPER_POPULATION_FILE)
    return Population()


