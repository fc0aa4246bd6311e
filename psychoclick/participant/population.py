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
    """Where participants come from. Log-normal threshold and width, Beta rates.

    ``psychoclick calibrate`` fits the threshold median and spread, the width median and
    the false-alarm and lapse means; the width spread (0.2), the Beta concentrations (8)
    and the integration time (10 ms) are estimates it does not fit (docs/model.md gives
    their ranges and how much the predicted Table 1 depends on each)."""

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
        a_l, b_l = (self.lapse_mean * self.lapse_concentration,
                    (1 - self.lapse_mean) * self.lapse_concentration)
        la = betaincinv(a_l, b_l, u[..., 1])
        # g + l < 1 (a participant who guesses 'yes' with g and misses with l; eq. of the
        # participant model): two independent Beta draws may break it (g = 0.42, l = 0.60
        # for means 0.15), which no participant can be. There, and only there, the lapse
        # is drawn from its Beta truncated to [0, 1 - g) by the same uniform (the inverse
        # CDF at u * I_{1-g}), so every draw that is valid stays what it was.
        # (A U-shaped Beta, concentration < 1, can even give g = 1.0 in floating point:
        # the largest double below 1 then, and l = 0 where nothing fits beside it.)
        bad = fa + la >= 1
        if np.any(bad):
            from scipy.special import betainc

            fa = np.minimum(fa, np.nextafter(1.0, 0.0))
            room = np.nextafter(1.0 - fa, 0.0)
            truncated = betaincinv(a_l, b_l, u[..., 1] * betainc(a_l, b_l, room))
            la = np.where(bad, np.minimum(truncated, room), la)
            la = np.where(fa + la >= 1, 0.0, la)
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

#: the closed range [lo, hi] of every number of a population file (and of a protocol's
#: ``press`` override): wide around the paper's values, narrow enough that no draw
#: overflows or underflows (exp(3 z) of a log-normal, Beta shapes far from 0)
POPULATION_BOUNDS: dict[str, tuple[float, float]] = {
    "threshold_median_n": (1e-6, 10.0), "threshold_log_sd": (0.0, 3.0),
    "width_median": (1e-3, 10.0), "width_log_sd": (0.0, 3.0),
    "false_alarm_mean": (0.0, 0.5), "false_alarm_concentration": (0.1, 1e4),
    "lapse_mean": (0.0, 0.5), "lapse_concentration": (0.1, 1e4),
    "integration_time_s": (1e-4, 1.0),
}
PRESS_BOUNDS: dict[str, tuple[float, float]] = {
    "peak_force_median_n": (0.01, 100.0), "press_rate_median_n_s": (0.01, 1e4),
    "hold_median_s": (1e-3, 10.0), "release_rate_median_n_s": (0.01, 1e4),
    "sensor_noise_n": (0.0, 1.0),
    **{f"{p}_{w}_sigma": (0.0, 2.0) for p in ("peak_force", "press_rate", "hold", "release_rate")
       for w in ("between", "within")},
}
assert set(POPULATION_BOUNDS) == _POP_KEYS - {"press"} and set(PRESS_BOUNDS) == _PRESS_KEYS


def _prefix(source: str) -> str:
    return f"{source}: " if source else ""


def _check_keys(data: dict, known: set[str], what: str, where: str) -> None:
    """Unknown keys are an error naming each, with the closest known key."""
    import difflib

    unknown = sorted(map(str, set(data) - known))
    if unknown:
        hints = [f"{k!r} (did you mean {m[0]!r}?)" if (m := difflib.get_close_matches(k, known, 1))
                 else repr(k) for k in unknown]
        raise ParameterError(f"{where}unknown {what} key(s) {', '.join(hints)}")


def _shown(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _numbers(data: dict, where: str) -> dict[str, float]:
    """Every value a finite number (not a bool, not text), as a float."""
    import math

    out = {}
    for key, value in data.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ParameterError(f"{where}'{key}' must be a number (got {key}={_shown(value)})")
        try:
            x = float(value)
        except OverflowError:  # an integer beyond the float range
            x = math.inf
        if not math.isfinite(x):
            raise ParameterError(f"{where}'{key}' must be a finite number (got {key}={_shown(value)})")
        out[key] = x
    return out


def _within(obj, bounds: dict[str, tuple[float, float]], where: str) -> None:
    # after the dataclass's own rules, so that their messages come first
    for key, (lo, hi) in bounds.items():
        x = getattr(obj, key)
        if not lo <= x <= hi:
            raise ParameterError(f"{where}'{key}' must be in [{lo:g}, {hi:g}] (got {key}={x!r})")


def press_from_dict(data: object, *, where: str = "") -> PressModel:
    """A press model from its mapping (a population file's ``press``), every number finite
    and within :data:`PRESS_BOUNDS`; ``where`` prefixes the messages."""
    if not isinstance(data, dict):
        raise ParameterError(f"{where}'press' must be a mapping (got {data!r})")
    _check_keys(data, _PRESS_KEYS, "press", where)
    try:
        press = PressModel(**_numbers(data, f"{where}press: "))
    except ParameterError as exc:
        raise ParameterError(str(exc) if str(exc).startswith(where) else f"{where}press: {exc}") from exc
    _within(press, PRESS_BOUNDS, f"{where}press: ")
    return press


def population_from_dict(data: object, *, source: str = "<dict>") -> Population:
    """A population from the population-file mapping; every problem a ParameterError
    naming ``source`` (nothing if empty), the key, the rule and the value."""
    where = _prefix(source)
    if not isinstance(data, dict):
        raise ParameterError(f"{where}a population must be a mapping (got {type(data).__name__})")
    _check_keys(data, _POP_KEYS, "population", where)
    kw: dict = _numbers({k: v for k, v in data.items() if k != "press"}, where)
    if "press" in data:
        kw["press"] = press_from_dict(data["press"], where=where)
    try:
        pop = Population(**kw)
    except ParameterError as exc:
        raise ParameterError(f"{where}{exc}") from exc
    _within(pop, POPULATION_BOUNDS, where)
    return pop


def load_population(path: str | Path) -> Population:
    """Read a population file (YAML, bounded like every file psychoclick reads:
    :mod:`psychoclick.yaml_lines`)."""
    from psychoclick.yaml_lines import load_yaml_with_lines, shown_path

    path = Path(path)
    data, _ = load_yaml_with_lines(path, what="population", error=ParameterError)
    return population_from_dict(data, source=shown_path(path))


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


