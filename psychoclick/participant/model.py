"""The simulated participant: a yes/no answer from the tactile stimulus (paper-notes section 6).

After each press the participant answers "did you feel a click?". The answer follows from
what the fingertip received, never from the condition's name:

    P(yes) = g + (1 - g - l) Phi((ln s - ln theta_p) / sigma_w)

* s, the effective size of the tangential-force change at f2 (N): the measured step
  (:class:`~psychoclick.device.tactile.TactileFeatures`) weighted by its sharpness,
  s = step / (1 + duration / tau_c). A change spread over more than the integration time of
  the rapidly-adapting mechanoreceptors (tau_c = 10 ms, estimate; RA/Pacinian afferents
  respond to transients of a few ms) feels less like a click: this is what makes a slow,
  open-loop reversal weaker than a controlled 2 ms one of the same size. C0 has s = 0.
* theta_p, the participant's threshold (N), log-normal across participants (Monnoyer et al.
  2017: fingertip impedance, hence sensitivity, varies between people with a log-normal
  spread); sigma_w, the width of the psychometric function in ln units (Weber-like
  discrimination, Gueorguiev et al. 2017: ~11 % for friction changes; wider here because a
  yes/no task adds criterion noise);
* g, the false-alarm rate (a "yes" with no stimulus: the press itself, expectation), and l,
  the lapse rate (a miss whatever the stimulus), both Beta-distributed across participants.

Defaults are the calibration of ``psychoclick calibrate`` on the paper's Table 1, stored
in ``psychoclick/participant/data/population_paper.yaml``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np
import yaml
from scipy.special import betaincinv, ndtr

from psychoclick.device.press import PressModel, PressProfile
from psychoclick.device.tactile import TactileFeatures
from psychoclick.errors import ParameterError, require

DATA_DIR = Path(__file__).parent / "data"
PAPER_POPULATION_FILE = DATA_DIR / "population_paper.yaml"


def effective_stimulus_n(step_n, duration_s, integration_time_s: float):
    """s = step / (1 + duration / tau_c), element-wise (module docstring)."""
    return np.asarray(step_n) / (1.0 + np.asarray(duration_s) / integration_time_s)


def p_yes(s_n, threshold_n, width, false_alarm, lapse):
    """The psychometric function; s = 0 gives exactly the false-alarm rate."""
    s = np.asarray(s_n, dtype=float)
    with np.errstate(divide="ignore"):
        z = (np.log(np.where(s > 0, s, 1.0)) - np.log(threshold_n)) / width
    phi = np.where(s > 0, ndtr(z), 0.0)
    return false_alarm + (1.0 - false_alarm - lapse) * phi


@dataclass(frozen=True, kw_only=True)
class Participant:
    """One simulated person: psychometric parameters and a typical press."""

    id: str
    threshold_n: float
    width: float
    false_alarm: float
    lapse: float
    integration_time_s: float
    press: PressProfile

    def __post_init__(self) -> None:
        require(self.threshold_n > 0, f"'threshold_n' must be > 0 (got threshold_n={self.threshold_n})")
        require(self.width > 0, f"'width' must be > 0 (got width={self.width})")
        require(0 <= self.false_alarm and 0 <= self.lapse and self.false_alarm + self.lapse < 1,
                f"'false_alarm' + 'lapse' must be in [0, 1) (got false_alarm={self.false_alarm}, "
                f"lapse={self.lapse})")

    def stimulus(self, f: TactileFeatures) -> float:
        return f.lateral_step_n / (1.0 + f.lateral_step_duration_s / self.integration_time_s)

    def p_yes(self, f: TactileFeatures) -> float:
        # the scalar form of :func:`p_yes` (no array machinery on the per-trial path)
        s = self.stimulus(f)
        if s <= 0:
            return self.false_alarm
        z = (math.log(s) - math.log(self.threshold_n)) / self.width
        return self.false_alarm + (1.0 - self.false_alarm - self.lapse) * float(ndtr(z))

    def answer(self, f: TactileFeatures, rng: np.random.Generator) -> tuple[bool, float]:
        """(yes?, P(yes)) for one press, drawn from the trial's own generator."""
        p = self.p_yes(f)
        return bool(rng.random() < p), p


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

    def _beta(self, mean: float, conc: float, u: np.ndarray) -> np.ndarray:
        return betaincinv(mean * conc, (1 - mean) * conc, u)

    def draw_from_normals(self, ids: list[str], z: np.ndarray, press_rngs) -> list[Participant]:
        """Participants from standard normals z (n, 4) (common random numbers for the
        calibration) and one generator per participant for the typical press."""
        u = ndtr(z[:, 2:4])
        thr = self.threshold_median_n * np.exp(self.threshold_log_sd * z[:, 0])
        wid = self.width_median * np.exp(self.width_log_sd * z[:, 1])
        fa = self._beta(self.false_alarm_mean, self.false_alarm_concentration, u[:, 0])
        la = self._beta(self.lapse_mean, self.lapse_concentration, u[:, 1])
        return [Participant(id=pid, threshold_n=float(thr[i]), width=float(wid[i]),
                            false_alarm=float(fa[i]), lapse=float(la[i]),
                            integration_time_s=self.integration_time_s,
                            press=self.press.participant_typical(press_rngs[i]))
                for i, pid in enumerate(ids)]

    def draw(self, ids: list[str], seqs: list[np.random.SeedSequence]) -> list[Participant]:
        """Participants from their own seed streams, one SeedSequence each, so adding
        participants never changes the others (see :mod:`psychoclick.experiment.study`)."""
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


