"""What the fingertip receives: friction and lateral force from the simulated vibration.

Models and constants (paper-notes section 5; all estimates, ours, unless marked):

* Squeeze-film friction reduction against the normal (bending) peak-to-peak displacement
  A = 2 |U_B| / w:  mu(A) = mu0 (1 - R (1 - exp(-A / A_c))), R = 0.8, A_c = 1 um, mu0 = 1.0
  (shape after Biet et al. 2007 and Wiertlewski et al., PNAS 2016).
* Elliptical motion pushes the pulp sideways (paper section 1; Fig. 1):
  F_lat = k mu0 F_N e s(A), with the ellipse factor e = 2 Im(conj(U_L) U_B) / (|U_L|^2 + |U_B|^2),
  which is +1 for the paper's quadrature at equal amplitudes, -1 after the inversion, and 0
  for a standing wave (one mode alone, or the modes in phase); s(A) = 1 - exp(-A / A_s),
  A_s = 0.3 um, makes the push grow with the normal motion that drives it and saturate
  once the pulp is lifted off each cycle. The push is delivered while in contact, so its
  scale is the dry friction mu0 F_N, not the squeeze-film average mu(A) F_N (which would
  make a larger ellipse push less: the intermittent contact that lowers mean friction is the
  same one that transmits the push, Vezzoli et al. 2017, Ghenna et al. 2017); k = 0.08,
  an estimate below the 0.1-0.3 of paper-notes section 5 (docs/model.md gives why and how
  much the predicted Table 1 depends on it).
  0.3 m/s on both modes at 0.7 N gives 56 mN, so the reversal is a ~110 mN step, within
  what comparable devices produce (UltraShiver up to 400 mN, eShiver +-300 mN).
* Pressing stores shear in the pulp, c_s F_N with c_s = 0.05; when friction drops, the
  part above the new friction is released: F_rel = c_s F_N (1 - mu/mu0). This is the only
  tangential event of bending alone (C2): a friction drop that releases the stored shear.

The stimulus part of the tangential force is F_t = F_lat + F_rel (the stored shear that just
follows the press is no stimulus). Per trial, :func:`features` measures its change at f2:
the size (largest |F_t(t) - F_t(t_f2 - 1 ms)| within 10 ms after f2), the 10-90 % duration of
that change, its rate, the friction drop at f2 and the largest one up to 10 ms after f2,
and the change at f1 (the switch-on: size and 10-90 % duration, measured the same way). Nothing later than 10 ms after f2 enters a feature.

What a trial records, and what the features read (:func:`recorded_traces`): the friction
coefficient mu and the stimulus F_t, computed from the velocities and the normal force as a
device's wire delivers them (float32) and rounded to float32, the precision of
traces.parquet, whose ``friction_coefficient`` and ``lateral_force_n`` columns they are.
The features are functions of those two float32 traces alone, and every window they look
at lies inside the stored one (from 20 ms before f1, up to 10 ms after f2, before the
stored 50 ms after the release; the plate is at rest, mu = mu0 and F_t = 0, before the
drive starts at f1 or later), so a trial's features are recomputed from traces.parquet
exactly (:func:`features_from_trace`, :func:`session_features`), and the in-process
simulation, the emulator and a device's stream give the same numbers for the same samples.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numba as nb
import numpy as np

from psychoclick.errors import require
from psychoclick.record.format import FEATURE_COLUMNS as FORMAT_FEATURES

PRE_S = 1e-3
WINDOW_S = 10e-3


@dataclass(frozen=True, kw_only=True)
class TactileModel:
    mu0: float = 1.0
    friction_reduction: float = 0.8
    friction_amplitude_m: float = 1e-6
    lateral_gain: float = 0.08
    lateral_amplitude_m: float = 0.3e-6
    shear_coefficient: float = 0.05

    def __post_init__(self) -> None:
        require(self.mu0 > 0, f"'mu0' must be > 0 (got mu0={self.mu0})")
        require(0 <= self.friction_reduction <= 1,
                f"'friction_reduction' must be in [0, 1] (got friction_reduction={self.friction_reduction})")
        for f in ("friction_amplitude_m", "lateral_amplitude_m"):
            require(getattr(self, f) > 0, f"'{f}' must be > 0 (got {f}={getattr(self, f)})")


@dataclass(frozen=True, kw_only=True)
class TactileFeatures:
    """What a participant model may use. Forces in N, times in s from the trial start."""

    lateral_step_n: float
    lateral_step_duration_s: float
    lateral_step_rate_n_s: float
    friction_drop: float
    max_friction_drop: float
    onset_step_n: float
    onset_step_duration_s: float
    t_stimulus_s: float | None

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def tactile_traces(u_m_s: np.ndarray, force_n: np.ndarray, drive_frequency_hz,
                   model: TactileModel, *, parallel: bool = True
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(friction coefficient, lateral force, stimulus tangential force) per sample, in
    float64 (the formulas of the module docstring).

    u_m_s: (T, 4) or (n, T, 4) [U_Bd, U_Bq, U_Ld, U_Lq]; force_n: (T,) or (n, T), the true
    normal force; drive_frequency_hz: scalar or (n,).
    """
    single = u_m_s.ndim == 2
    u = np.ascontiguousarray(u_m_s[None] if single else u_m_s, dtype=np.float64)
    f = np.ascontiguousarray(force_n[None] if single else force_n, dtype=np.float64)
    w = 2 * math.pi * np.broadcast_to(np.asarray(drive_frequency_hz, dtype=float), (u.shape[0],))
    mu = np.empty(f.shape)
    lat = np.empty(f.shape)
    stim = np.empty(f.shape)
    kernel = _tactile_parallel if parallel and u.shape[0] > 4 else _tactile_serial
    kernel(u, f, np.ascontiguousarray(w), model.mu0, model.friction_reduction,
                    model.friction_amplitude_m, model.lateral_gain, model.lateral_amplitude_m,
                    model.shear_coefficient, mu, lat, stim)
    return (mu[0], lat[0], stim[0]) if single else (mu, lat, stim)


def recorded_traces(u_m_s: np.ndarray, force_n: np.ndarray, drive_frequency_hz: float,
                    model: TactileModel) -> tuple[np.ndarray, np.ndarray]:
    """What a trial records of the fingertip (module docstring): the friction coefficient
    and the stimulus tangential force F_t = F_lat + F_rel, float32, from the velocities
    (T, 4) and the normal force (T,) rounded to float32 first (what a device's wire
    delivers). These are a trace's ``friction_coefficient`` and ``lateral_force_n``, and
    all that :func:`features` reads."""
    mu, _, stim = tactile_traces(np.asarray(u_m_s, dtype=np.float32),
                                 np.asarray(force_n, dtype=np.float32), drive_frequency_hz,
                                 model, parallel=False)
    return mu.astype(np.float32), stim.astype(np.float32)


@nb.njit(cache=True, inline="always")
def _tactile_sample(ubd, ubq, uld, ulq, fk, w, mu0, red, a_c, k_lat, a_s, c_s
                    ):  # pragma: no cover - compiled; checked against the formulas in tests
    """(mu, lateral force, stimulus) of one sample (module docstring); the one formula of
    :func:`tactile_traces` and :func:`window_features`."""
    ub2 = ubd * ubd + ubq * ubq
    if ub2 == 0.0:
        # no normal motion: full friction, no push, nothing released
        return mu0, 0.0, 0.0
    amp_pp = 2.0 * math.sqrt(ub2) / w
    e_c = math.exp(-amp_pp / a_c)
    e_s = e_c if a_c == a_s else math.exp(-amp_pp / a_s)
    mu = mu0 * (1.0 - red * (1.0 - e_c))
    power = ub2 + uld * uld + ulq * ulq
    # 2 Im(conj(U_L) U_B) / (|U_L|^2 + |U_B|^2); power >= ub2 > 0
    ellipse = 2.0 * (uld * ubq - ulq * ubd) / power
    fn = fk if fk > 0.0 else 0.0
    lat = k_lat * mu0 * fn * ellipse * (1.0 - e_s)
    return mu, lat, lat + c_s * fn * (1.0 - mu / mu0)


def _tactile_kernel(u, f, w, mu0, red, a_c, k_lat, a_s, c_s, mu_out, lat_out, stim_out
                    ):  # pragma: no cover - compiled
    n, steps = f.shape
    for i in nb.prange(n):
        for k in range(steps):
            mu_out[i, k], lat_out[i, k], stim_out[i, k] = _tactile_sample(
                u[i, k, 0], u[i, k, 1], u[i, k, 2], u[i, k, 3], f[i, k], w[i], mu0, red, a_c,
                k_lat, a_s, c_s)


# threads pay off on batches only; one trial runs serially (prange is range there)
_tactile_parallel = nb.njit(cache=True, parallel=True, nogil=True)(_tactile_kernel)
_tactile_serial = nb.njit(cache=True, nogil=True)(_tactile_kernel)


@nb.njit(cache=True, nogil=True)
def _change_kernel(stim, k, pre, window):  # pragma: no cover - compiled
    k0 = max(k - pre, 0)
    k1 = min(k + window, stim.size - 1)
    base = stim[k0]
    best = 0.0
    i_best = -1
    for j in range(k, k1 + 1):
        d = abs(stim[j] - base)
        if d > best:
            best = d
            i_best = j
    if i_best < 0 or best < 1e-12:
        return best if i_best >= 0 else 0.0, 0, max(i_best, k)
    i10 = -1
    i90 = -1
    for j in range(k, i_best + 1):
        r = abs(stim[j] - base) / best
        if i10 < 0 and r >= 0.1:
            i10 = j
        if r >= 0.9:
            i90 = j
            break
    return best, i90 - i10, i_best


def _change_at(stim: np.ndarray, k: int | None, period_s: float) -> tuple[float, float, int]:
    """(size, 10-90 % duration, index of the largest change) of the change after sample k:
    the largest |stim(t) - stim(t_k - 1 ms)| within 10 ms after k, and the time from 10 % to
    90 % of it."""
    if k is None or k >= stim.size:
        return 0.0, 0.0, -1
    size, n_dur, i = _change_kernel(np.ascontiguousarray(stim, dtype=np.float64), int(k),
                                    int(round(PRE_S / period_s)), int(round(WINDOW_S / period_s)))
    return float(size), n_dur * period_s, int(i)


def feature_end(k_f1: int | None, k_f2: int | None, period_s: float) -> int:
    """Last sample the features look at: 10 ms after f2 (or after f1 if f2 never came)."""
    last = k_f2 if k_f2 is not None else (k_f1 if k_f1 is not None else 0)
    return last + int(round(WINDOW_S / period_s))


#: columns of :func:`window_features`' output: the data format's features but the time of
#: the change at f2, which the events give (psychoclick.record.format.FEATURE_COLUMNS)
FEATURE_COLUMNS = tuple(c.name for c in FORMAT_FEATURES if c.name != "t_stimulus_s")


@nb.njit(cache=True, inline="always")
def _trace_features(m, s, k_f1, k_f2, period, pre, window, mu0,
                    out):  # pragma: no cover - compiled
    """The features of one trial (:data:`FEATURE_COLUMNS` order, into ``out``) from its
    recorded friction ``m`` and stimulus ``s`` (float64 arrays of float32 values, index 0 the
    first sample held), k_f1/k_f2 indices into them (-1: none): the one implementation, for
    a whole trace (:func:`features`), a stored window (:func:`features_from_trace`) and the
    feature-only path (:func:`window_features`)."""
    n = s.size
    # the change at f2 and at f1 (_change_at), the friction drops
    size = 0.0
    dur = 0.0
    if k_f2 >= 0 and k_f2 < n:
        size, n_dur, _ = _change_kernel(s, k_f2, pre, window)
        dur = n_dur * period
    onset = 0.0
    onset_dur = 0.0
    if k_f1 >= 0 and k_f1 < n:
        onset, n_onset, _ = _change_kernel(s, k_f1, pre, window)
        onset_dur = n_onset * period
    fdrop = 0.0
    if k_f2 >= 0:
        k0 = max(k_f2 - pre, 0)
        k1 = min(k_f2 + window, n - 1)
        fdrop = 1 - m[k0:k1 + 1].min() / m[k0]
    last = k_f2 if k_f2 >= 0 else (k_f1 if k_f1 >= 0 else 0)
    k_end = min(last + window, n - 1)
    out[0] = size
    out[1] = dur
    out[2] = size / dur if dur > 0 else (size / period if size > 0 else 0.0)
    out[3] = 0.0 if 0.0 > fdrop else fdrop  # Python's max(fdrop, 0.0)
    # before the first sample held the plate is at rest (mu = mu0 >= every mu)
    out[4] = 1 - m[:k_end + 1].min() / mu0
    out[5] = onset
    out[6] = onset_dur


@nb.njit(cache=True, nogil=True)
def _features_kernel(m, s, k_f1, k_f2, period, pre, window, mu0, out):  # pragma: no cover
    _trace_features(m, s, k_f1, k_f2, period, pre, window, mu0, out)


def features(mu: np.ndarray, stim: np.ndarray, k_f1: int | None, k_f2: int | None,
             period_s: float, model: TactileModel, *, first_sample: int = 0
             ) -> TactileFeatures:
    """The per-trial features from the recorded friction ``mu`` and stimulus ``stim``
    (:func:`recorded_traces`; float32 values) whose element 0 is the trial's sample
    ``first_sample`` (0: the whole trace; a stored window starts later); k_f1/k_f2 are
    sample indices from the trial start. They look no further than :func:`feature_end`,
    so a simulation that stops there gives the same features
    (``SimulatedDevice.run_features``)."""
    out = np.empty(len(FEATURE_COLUMNS))
    rel = [-1 if k is None else int(k) - int(first_sample) for k in (k_f1, k_f2)]
    if min(rel) < -1 or (k_f1 is not None and rel[0] < 0) or (k_f2 is not None and rel[1] < 0):
        raise ValueError(f"the traces start at sample {first_sample}, after an event (k_f1 "
                         f"{k_f1}, k_f2 {k_f2}): a stored trace starts 20 ms before f1")
    _features_kernel(np.ascontiguousarray(mu, dtype=np.float64),
                     np.ascontiguousarray(stim, dtype=np.float64), rel[0], rel[1],
                     float(period_s), int(round(PRE_S / period_s)),
                     int(round(WINDOW_S / period_s)), model.mu0, out)
    return TactileFeatures(**dict(zip(FEATURE_COLUMNS, out.tolist(), strict=True)),
                           t_stimulus_s=None if k_f2 is None else k_f2 * period_s)


def features_from_trace(trace, t_f1_s: float | None, t_f2_s: float | None, *,
                        sample_period_s: float, model: TactileModel | None = None
                        ) -> TactileFeatures:
    """A trial's features recomputed from its stored trace: ``trace`` maps ``t_s``,
    ``friction_coefficient`` and ``lateral_force_n`` to arrays (a trace of traces.parquet,
    as ``Session.traces`` or a ``pandas.DataFrame`` gives it), ``t_f1_s`` / ``t_f2_s`` are
    the trial's event times (trials.csv; None: not reached). Equal, bit for bit, to the
    features the trial recorded (tested on whole sessions)."""
    t_s = np.asarray(trace["t_s"], dtype=np.float64)
    if t_s.size == 0:
        raise ValueError("a trace holds at least one sample")

    def k(t):
        return None if t is None or t != t else int(round(t / sample_period_s))

    return features(np.asarray(trace["friction_coefficient"]),
                    np.asarray(trace["lateral_force_n"]), k(t_f1_s), k(t_f2_s),
                    sample_period_s, model or TactileModel(),
                    first_sample=int(round(t_s[0] / sample_period_s)))


def session_features(session_dir, *, sample_period_s: float = 1e-4,
                     model: TactileModel | None = None):
    """Every trial's features recomputed from a session's traces.parquet
    (:func:`features_from_trace`): a ``pandas.DataFrame`` with participant, trial_index and
    the feature columns of trials.csv, in trials.csv's order. ``model``: the tactile model
    the session ran with (the default's)."""
    import pandas as pd

    from psychoclick.errors import SessionError
    from psychoclick.record.session import read_record
    from psychoclick.record.traces import open_traces

    model = model or TactileModel()
    columns = ["t_s", "friction_coefficient", "lateral_force_n"]
    rows = []
    with read_record(session_dir) as record, open_traces(record.path, columns) as traces:
        if record.format_version < 3:
            raise SessionError(f"{record.path}: written in data format "
                               f"{record.format_version}, whose lateral_force_n is the lateral "
                               f"push alone: the features are recomputed from format 3 on")
        for r in record.trials[["participant", "trial_index", "t_f1_s", "t_f2_s"]].itertuples():
            trace = traces.read(r.participant, int(r.trial_index))
            f = features_from_trace({c: trace[c].to_numpy() for c in columns},
                                    None if pd.isna(r.t_f1_s) else float(r.t_f1_s),
                                    None if pd.isna(r.t_f2_s) else float(r.t_f2_s),
                                    sample_period_s=sample_period_s, model=model)
            rows.append({"participant": r.participant, "trial_index": int(r.trial_index),
                         **f.to_dict()})
    return pd.DataFrame(rows, columns=["participant", "trial_index",
                                       *(c.name for c in FORMAT_FEATURES)])


@nb.njit(cache=True)
def _window_features_kernel(u, force, w, starts, ns, k_f1, k_f2, period, pre, window, mu0, red,
                            a_c, k_lat, a_s, c_s, out):  # pragma: no cover - compiled
    n_max = 1
    for j in range(ns.size):
        n_max = max(n_max, ns[j])
    mu = np.empty(n_max)
    stim = np.empty(n_max)
    for j in range(ns.size):
        n = ns[j]
        start = starts[j]
        # before the first drive sample the plate is at rest: mu = mu0, no stimulus
        for k in range(start):
            mu[k] = mu0
            stim[k] = 0.0
        for k in range(start, n):
            r = k - start
            m_k, _, s_k = _tactile_sample(u[j, r, 0], u[j, r, 1], u[j, r, 2], u[j, r, 3],
                                          force[j, r], w[j], mu0, red, a_c, k_lat, a_s, c_s)
            # recorded_traces: what the record holds is float32
            mu[k] = np.float64(np.float32(m_k))
            stim[k] = np.float64(np.float32(s_k))
        _trace_features(mu[:n], stim[:n], k_f1[j], k_f2[j], period, pre, window, mu0, out[j])


def window_features(u_m_s: np.ndarray, force_n: np.ndarray, drive_frequency_hz: np.ndarray,
                    starts: np.ndarray, ns: np.ndarray, k_f1: np.ndarray, k_f2: np.ndarray,
                    period_s: float, model: TactileModel) -> np.ndarray:
    """:func:`features` of presses simulated from sample ``starts[j]`` to ``ns[j]``: u_m_s
    (N, W, 4) and force_n (N, W) hold samples start ... n - 1 (the plate is at rest before
    start), k_f1/k_f2 are -1 for None. Returns (N, 7) in :data:`FEATURE_COLUMNS` order, the
    numbers :func:`recorded_traces` then :func:`features` give on the whole trace (the
    velocities and force rounded to float32 as a wire delivers them, mu and F_t as the
    record holds them)."""
    out = np.empty((len(ns), len(FEATURE_COLUMNS)))
    w = 2 * math.pi * np.asarray(drive_frequency_hz, dtype=np.float64)
    wire = [np.asarray(a, dtype=np.float32).astype(np.float64) for a in (u_m_s, force_n)]
    _window_features_kernel(*wire, np.ascontiguousarray(w),
                            *(np.ascontiguousarray(a, dtype=np.int64)
                              for a in (starts, ns, k_f1, k_f2)),
                            float(period_s), int(round(PRE_S / period_s)),
                            int(round(WINDOW_S / period_s)), model.mu0,
                            model.friction_reduction, model.friction_amplitude_m,
                            model.lateral_gain, model.lateral_amplitude_m,
                            model.shear_coefficient, out)
    return out
