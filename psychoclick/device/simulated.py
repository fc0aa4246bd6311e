"""The simulated device: the plate, controller, force sensor and DSP logic in-process.

:class:`SimulatedDevice` implements the contract of :mod:`psychoclick.device.backend`
(:class:`DeviceBackend` and its result classes). The hardware path, :mod:`psychoclick.device.serial_backend`, talks
to the DSP over the wire protocol of docs/wire-protocol.md; ``psychoclick emulate`` is this
simulation behind that protocol.

One implementation of each stage, on arrays of trials: the sensor (the true force and its
noise segments), the click logic (:func:`~psychoclick.device.click.detect_events_batch`),
the drive (:func:`~psychoclick.device.click.drive_windows`,
:func:`~psychoclick.device.click.fill_drive`), the plate and controller
(:func:`~psychoclick.physics.loop.simulate`) and the tactile features
(:mod:`psychoclick.device.tactile`). :meth:`SimulatedDevice.run_batch` runs them on whole
presses, a trial being a batch of one; :meth:`SimulatedDevice.feature_arrays` on the part
of each press the features read.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from psychoclick.device import click
from psychoclick.device.backend import (
    BackendBase,
    FeatureResult,
    TrialResult,
    trial_events,
    trial_result,
)
from psychoclick.device.force import force_ranges, read_bounds
from psychoclick.device.press_model import PressArrays, PressModel, PressProfile
from psychoclick.device.tactile import (
    FEATURE_COLUMNS,
    WINDOW_S,
    TactileFeatures,
    TactileModel,
    window_features,
)
from psychoclick.device.trial_spec import TrialSpec
from psychoclick.errors import DeviceError
from psychoclick.physics.controller import SAMPLE_PERIOD_S
from psychoclick.physics.finger import FingerLoad
from psychoclick.physics.loop import simulate
from psychoclick.physics.plate import PlateParameters
from psychoclick.seedtree import child_normals, seed_array


@dataclass(kw_only=True)
class SimulatedDevice(BackendBase):
    """The paper's plate, controller, force sensor and DSP logic, simulated.

    plate: the true plate; controller_plate: what the controller was tuned on (default the
    same); finger: the finger's load on the plate; press_model: its sensor_noise_n is the
    force sensor's noise.
    """

    plate: PlateParameters = field(default_factory=PlateParameters)
    controller_plate: PlateParameters | None = None
    finger: FingerLoad = field(default_factory=FingerLoad)
    tactile: TactileModel = field(default_factory=TactileModel)
    press_model: PressModel = field(default_factory=PressModel)
    sample_period_s: float = SAMPLE_PERIOD_S
    name: str = "simulated"
    #: the same spec, press and seed give the same trial (what a resume relies on to
    #: recompute a missing trace); a hardware backend says False
    reproducible = True
    #: a session hands it up to 16 trials at once (run in chunks of CHUNK on THREADS)
    max_batch = 16
    CHUNK = 8
    THREADS = 2
    _rng: np.random.Generator = field(default_factory=np.random.default_rng, repr=False)
    _closed: bool = field(default=False, repr=False)

    def run_trial(self, spec: TrialSpec, press: PressProfile, *, seed: int | None = None,
                  max_samples: int | None = None) -> TrialResult:
        return self.run_batch([spec], [press], [seed], max_samples=max_samples)[0]

    def run_batch(self, specs: Sequence[TrialSpec], presses: Sequence[PressProfile],
                  seeds: Sequence[int | None], *, max_samples: int | None = None
                  ) -> list[TrialResult]:
        """Many trials in one kernel call per controller setting; identical to one at a time
        (the kernel is causal and per-trial, so padding the shorter trials changes nothing).

        max_samples: simulate each press only up to that many samples (the emulator's cut
        at a CONFIGURE's max_samples: an hour's hold costs no more than the cut). Every
        stage is causal, so a cut trial's traces are the first samples of the whole one,
        and its events those among them."""
        seeds = self.batch_seeds(specs, presses, seeds)
        period = self.sample_period_s
        table: dict[TrialSpec, int] = {}
        si = np.array([table.setdefault(s, len(table)) for s in specs], dtype=np.int64)
        sp = _spec_table(list(table), self, period)
        arrays = PressArrays.from_profiles(presses)
        try:
            seed_words = seed_array(np.array(seeds, dtype=object))
        except ValueError as exc:
            raise DeviceError(str(exc)) from exc
        bounds = read_bounds(arrays, sp["f2"][si], sp["release"][si],
                             self.press_model.sensor_noise_n, click.DEBOUNCE_SAMPLES, period)
        lengths = bounds[:, 0] if max_samples is None else np.minimum(bounds[:, 0], max_samples)
        out: list[TrialResult | None] = [None] * len(specs)
        # trials of similar length share a chunk (little padding), and each chunk is prepared
        # just before it runs: its arrays are still in cache when the kernels read them
        groups: dict[int, list[int]] = {}
        for i in range(len(specs)):
            groups.setdefault(int(sp["group"][si[i]]), []).append(i)
        groups = {g: sorted(idx, key=lambda i: lengths[i]) for g, idx in groups.items()}
        chunks = [(g, np.array(idx[k:k + self.CHUNK])) for g, idx in groups.items()
                  for k in range(0, len(idx), self.CHUNK)]

        def run_chunk(chunk) -> None:
            g, rows = chunk
            settings, fidelity, open_loop = sp["groups"][g]
            ns = lengths[rows]
            m, w = rows.size, int(ns.max())
            offsets = np.arange(m, dtype=np.int64) * w
            # the true force and the sensor's readings, zero after a shorter trial's end
            true = np.zeros(m * w)
            force_ranges(arrays, rows, np.zeros(m), ns, offsets, true, period)
            meas = np.zeros(m * w)
            sensor_readings(arrays, rows, seed_words, bounds, ns, offsets,
                            self.press_model.sensor_noise_n, period, meas)
            ev = click.detect_events_batch(meas, offsets, ns, f1_n=sp["f1"][si[rows]],
                                           f2_n=sp["f2"][si[rows]],
                                           release_n=sp["release"][si[rows]])
            win = click.drive_windows(ev[:, 0], ev[:, 1], ev[:, 2], ns, sp["b_on"][si[rows]],
                                      sp["l_on"][si[rows]], sp["inv_at"][si[rows]],
                                      sp["inv_delay"][si[rows]])
            # padding after a shorter trial: drive off, no force (changes nothing before it)
            setpoints = np.zeros((m, w, 4))
            enable = np.zeros((m, w, 2), dtype=bool)
            click.fill_drive(win, np.zeros(m), ns, sp["drive"][si[rows]], setpoints, enable)
            cmd = setpoints
            if open_loop:
                cmd = np.zeros((m, w, 4))
                click.fill_drive(win, np.zeros(m), ns, sp["drive_open"][si[rows]], cmd,
                                 np.zeros((m, w, 2), dtype=bool))
            res = simulate(self.plate, cmd, enable=enable, force_n=true.reshape(m, w),
                           drive_frequency_hz=sp["hz"][si[rows]], settings=settings,
                           controller_plate=self.controller_plate, finger=self.finger,
                           fidelity=fidelity, closed_loop=not open_loop, parallel=False,
                           trace_dtype=np.float32)  # the precision of the wire and the record
            for j, i in enumerate(rows):
                n, o = int(ns[j]), int(offsets[j])
                events = click.ClickEvents(
                    k_f1=_k(ev[j, 0]), k_f2=_k(ev[j, 1]), k_release=_k(ev[j, 2]),
                    flags=click.flags_from_bits(int(ev[j, 3])))
                out[i] = trial_result(
                    spec=specs[i], press=presses[i], seed=seeds[i], sample_period_s=period,
                    events=events, force_true_n=true[o:o + n], force_n=meas[o:o + n],
                    setpoints_m_s=setpoints[j, :n], u_m_s=res.u_m_s[j, :n],
                    v_v=res.v_v[j, :n], tactile=self.tactile)

        # two chunks at a time on two threads: the compiled stages release the GIL, and a
        # chunk's arrays stay in its core's cache (numba's own threads inside one chunk lost
        # to cache misses and spinning here). Results do not depend on the order.
        if len(chunks) > 1 and self.THREADS > 1:
            with ThreadPoolExecutor(max_workers=self.THREADS) as pool:
                list(pool.map(run_chunk, chunks))
        else:
            for chunk in chunks:
                run_chunk(chunk)
        return out  # type: ignore[return-value]

    def run_features(self, specs: Sequence[TrialSpec], presses: Sequence[PressProfile],
                     seeds: Sequence[int]) -> list[FeatureResult]:
        """Events and features of many presses, simulating only what the features need.

        Identical to ``run_batch`` (tested) but much cheaper: the sensor is read until just
        past f2 and around the release only (:class:`~psychoclick.device.force.SensorNoise`; exact
        but for events that need an 8-sd noise excursion, probability < 1e-15 a trial), and
        the plate is simulated from the first drive sample, before which it is exactly at
        rest, to 10 ms after f2 (:func:`~psychoclick.device.tactile.feature_end`). The carrier
        fidelity's absolute carrier phase then differs, which changes its lock-in output by
        ~1e-4 relative; the averaged fidelity is exactly time-invariant. The work is done
        on arrays by :meth:`feature_arrays`.
        """
        if len(presses) != len(specs) or len(seeds) != len(specs):
            raise DeviceError(f"run_features needs as many presses and seeds as specs (got "
                              f"{len(specs)}, {len(presses)}, {len(seeds)})")
        table: dict[TrialSpec, int] = {}
        index = np.array([table.setdefault(s, len(table)) for s in specs], dtype=np.int64)
        fa = self.feature_arrays(list(table), index, PressArrays.from_profiles(presses),
                                 np.array([int(s) for s in seeds], dtype=object))
        events = [trial_events(click.ClickEvents(
            k_f1=None if a < 0 else int(a), k_f2=None if b < 0 else int(b),
            k_release=None if c < 0 else int(c), flags=click.flags_from_bits(int(f))),
            self.sample_period_s)
            for a, b, c, f in zip(fa.k_f1, fa.k_f2, fa.k_release, fa.flags, strict=True)]
        # the peak force as a trial records it (float32; a press's hold reaches its peak)
        return [FeatureResult(spec=spec, seed=int(seed), events=ev,
                              features=fa.features_of(j, self.sample_period_s),
                              peak_force_n=float(np.float32(press.peak_force_n)))
                for j, (spec, press, seed, ev) in enumerate(zip(specs, presses, seeds, events,
                                                                strict=True))]

    def feature_arrays(self, specs: Sequence[TrialSpec], spec_index: np.ndarray,
                       presses: PressArrays, seeds: np.ndarray) -> FeatureArrays:
        """:meth:`run_features` on arrays: trial j runs ``specs[spec_index[j]]`` with press j
        and device seed ``seeds[j]`` (0 <= seed < 2^64). Every stage is a compiled loop over
        the trials (press bounds, sensor noise, click logic, drive windows, tactile features);
        the plate runs in batches of trials of similar length through
        :func:`~psychoclick.physics.loop.simulate`, as :meth:`run_batch` runs it."""
        self.check_open()
        period = self.sample_period_s
        noise = self.press_model.sensor_noise_n
        si = np.asarray(spec_index, dtype=np.int64)
        try:
            seeds = seed_array(seeds)
        except ValueError as exc:
            raise DeviceError(str(exc)) from exc
        if not (len(si) == len(presses) == len(seeds)):
            raise DeviceError(f"feature_arrays needs as many presses and seeds as trials (got "
                              f"{len(si)}, {len(presses)}, {len(seeds)})")
        n_trials = len(si)
        sp = _spec_table(specs, self, period)
        f1, f2, rel = sp["f1"][si], sp["f2"][si], sp["release"][si]
        bounds = read_bounds(presses, f2, rel, noise, click.DEBOUNCE_SAMPLES, period)
        n_all, k_rise, k_low, k_need, k_stop = bounds.T
        # the sensor read over the rise (segment 0) and the low fall (segment 2) only
        rows = np.arange(n_trials)
        off_rise = _offsets(k_need)
        off_low = off_rise[-1] + k_need[-1] + _offsets(k_stop) if n_trials else off_rise
        meas = np.empty(int(k_need.sum() + k_stop.sum()))
        child_normals(seeds, 0, k_need, off_rise, noise, meas)
        child_normals(seeds, 2, k_stop, off_low, noise, meas)
        force_ranges(presses, np.r_[rows, rows], np.r_[np.zeros_like(k_low), k_low],
                     np.r_[k_need, k_stop], np.r_[off_rise, off_low], meas, period, add=True)
        ev = click.detect_events_batch(meas, off_rise, k_need, f1_n=f1, f2_n=f2, release_n=rel)
        k_rel = click.find_release_batch(meas, off_low, k_stop, rel)
        k_f1, k_f2, flags = ev[:, 0].copy(), ev[:, 1].copy(), np.zeros(n_trials, dtype=np.int64)
        k_release = np.where(k_rel >= 0, k_rel + k_low, -1)
        redo = np.flatnonzero((k_f2 < 0) | (k_rel < 0))
        if redo.size:
            # f2 not reached in the rise (or no release found): the whole press, as in run_batch
            ev_full = self._full_press_events(presses, redo, seeds, bounds, f1, f2, rel)
            k_f1[redo], k_f2[redo], k_release[redo], flags[redo] = ev_full.T
        window = int(round(WINDOW_S / period))
        last = np.where(k_f2 >= 0, k_f2, np.where(k_f1 >= 0, k_f1, 0))
        n = np.minimum(last + window + 1, n_all)
        win = click.drive_windows(k_f1, k_f2, k_release, n, sp["b_on"][si], sp["l_on"][si],
                                  sp["inv_at"][si], sp["inv_delay"][si])
        start = win[:, 4]
        feats = np.empty((n_trials, len(FEATURE_COLUMNS)))
        hz = sp["hz"][si]
        idle = np.flatnonzero(start >= n)
        if idle.size:  # nothing driven: the plate stays at rest, no stimulus
            feats[idle] = window_features(np.zeros((idle.size, 1, 4)), np.zeros((idle.size, 1)),
                                          hz[idle], n[idle], n[idle], k_f1[idle], k_f2[idle],
                                          period, self.tactile)
        driven = np.flatnonzero(start < n)
        group = sp["group"][si[driven]]
        for g in np.unique(group):
            settings, fidelity, open_loop = sp["groups"][g]
            for rows_b in _buckets(driven[group == g], n - start):
                m, w = rows_b.size, int((n[rows_b] - start[rows_b]).max())
                cmd = np.zeros((m, w, 4))
                en = np.zeros((m, w, 2), dtype=bool)
                click.fill_drive(win[rows_b], start[rows_b], n[rows_b],
                                 sp["drive_open" if open_loop else "drive"][si[rows_b]], cmd, en)
                f_win = np.zeros((m, w))
                force_ranges(presses, rows_b, start[rows_b], n[rows_b] - start[rows_b],
                             np.arange(m) * w, f_win.reshape(-1), period)
                res = simulate(self.plate, cmd, enable=en, force_n=f_win,
                               drive_frequency_hz=hz[rows_b], settings=settings,
                               controller_plate=self.controller_plate, finger=self.finger,
                               fidelity=fidelity, closed_loop=not open_loop,
                               trace_dtype=np.float32,  # as run_batch keeps them
                               voltages=False)  # the features read only the velocities
                feats[rows_b] = window_features(res.u_m_s, f_win, hz[rows_b], start[rows_b],
                                                n[rows_b], k_f1[rows_b], k_f2[rows_b], period,
                                                self.tactile)
        return FeatureArrays(k_f1=k_f1, k_f2=k_f2, k_release=k_release, flags=flags,
                             features=feats)

    def _full_press_events(self, presses, rows, seeds, bounds, f1, f2, rel) -> np.ndarray:
        """detect_events on the whole sensor trace of the presses ``rows``
        (:func:`sensor_readings`, as :meth:`run_batch` reads them)."""
        n_all = bounds[rows, 0]
        off = _offsets(n_all)
        meas = np.empty(int(n_all.sum()))
        sensor_readings(presses, rows, seeds, bounds, n_all, off,
                        self.press_model.sensor_noise_n, self.sample_period_s, meas)
        return click.detect_events_batch(meas, off, n_all, f1_n=f1[rows], f2_n=f2[rows],
                                         release_n=rel[rows])

    def _open_loop_voltages(self, spec: TrialSpec, cmd: np.ndarray) -> np.ndarray:
        """The voltages the (nominal, unloaded) plate needs for the set-points: V = U/steady."""
        nominal = self.controller_plate or self.plate
        v = np.zeros_like(cmd)
        for m, mode in enumerate(nominal.modes):
            per_volt = mode.steady_velocity(1.0, spec.drive_frequency_hz)
            vv = (cmd[:, 2 * m] + 1j * cmd[:, 2 * m + 1]) / per_volt
            v[:, 2 * m], v[:, 2 * m + 1] = vv.real, vv.imag
        return v


@dataclass(frozen=True, kw_only=True, eq=False)
class FeatureArrays:
    """Events (sample indices, -1 for None; flags as :data:`click.FLAG_BITS`) and tactile
    features ((N, 7), :data:`~psychoclick.device.tactile.FEATURE_COLUMNS`) of many presses."""

    k_f1: np.ndarray
    k_f2: np.ndarray
    k_release: np.ndarray
    flags: np.ndarray
    features: np.ndarray

    def column(self, name: str) -> np.ndarray:
        return self.features[:, FEATURE_COLUMNS.index(name)]

    def features_of(self, j: int, sample_period_s: float) -> TactileFeatures:
        k2 = int(self.k_f2[j])
        return TactileFeatures(**{c: float(v) for c, v in zip(FEATURE_COLUMNS, self.features[j],
                                                              strict=True)},
                               t_stimulus_s=None if k2 < 0 else k2 * sample_period_s)


def sensor_readings(presses: PressArrays, rows: np.ndarray, seeds: np.ndarray,
                    bounds: np.ndarray, ns: np.ndarray, offsets: np.ndarray, noise_n: float,
                    sample_period_s: float, out: np.ndarray) -> None:
    """What the force sensor reads for presses ``rows``, samples 0 ... ns[j] - 1, into
    ``out[offsets[j]:]``: the true force plus the noise of the trial's three segments
    (:class:`~psychoclick.device.force.SensorNoise`; ``bounds`` of
    :func:`~psychoclick.device.force.read_bounds`, ``seeds`` as
    :func:`~psychoclick.seedtree.seed_array` gives them). A press cut before its end reads
    each segment's first values: a generator's stream does not depend on how much of it is
    drawn."""
    ns = np.asarray(ns, dtype=np.int64)
    edges = [np.zeros_like(ns), bounds[rows, 1], bounds[rows, 2], bounds[rows, 0]]
    for s in range(3):
        a, b = np.minimum(edges[s], ns), np.minimum(edges[s + 1], ns)
        child_normals(seeds[rows], s, b - a, offsets + a, noise_n, out)
    force_ranges(presses, rows, np.zeros_like(ns), ns, offsets, out, sample_period_s, add=True)


def _k(k) -> int | None:
    return None if k < 0 else int(k)


def _offsets(counts: np.ndarray) -> np.ndarray:
    out = np.zeros(len(counts), dtype=np.int64)
    np.cumsum(counts[:-1], out=out[1:])
    return out


#: a batch of the plate kernel holds trials whose lengths are within this ratio (padding
#: costs kernel steps), and at most this many trials
_BUCKET_RATIO = 1.25
_BUCKET_SIZE = 256


def _buckets(rows: np.ndarray, widths: np.ndarray) -> list[np.ndarray]:
    """``rows`` in batches of similar width (geometric bins of ratio 1.25). The result does
    not depend on the batching: the kernel is per trial."""
    if rows.size == 0:
        return []
    rows = rows[np.argsort(widths[rows], kind="stable")]
    bins = np.floor(np.log(widths[rows]) / np.log(_BUCKET_RATIO)).astype(np.int64)
    cuts = np.flatnonzero(np.diff(bins)) + 1
    out = []
    for part in np.split(rows, cuts):
        out += [part[i:i + _BUCKET_SIZE] for i in range(0, part.size, _BUCKET_SIZE)]
    return out


def _spec_table(specs: Sequence[TrialSpec], device: SimulatedDevice, period: float) -> dict:
    """Per distinct spec, the numbers the compiled stages need: thresholds, the condition
    program (:func:`~psychoclick.device.click.spec_codes`), the drive of
    :func:`~psychoclick.device.click.fill_drive` (the set-points of
    :func:`~psychoclick.device.click.setpoint_rows`, and their open-loop voltages,
    :meth:`SimulatedDevice._open_loop_voltages`) and the controller group."""
    groups: dict[tuple, int] = {}
    t: dict[str, list] = {k: [] for k in ("f1", "f2", "release", "b_on", "l_on", "inv_at",
                                          "inv_delay", "hz", "group", "drive", "drive_open")}
    for spec in specs:
        t["f1"].append(spec.f1_n)
        t["f2"].append(spec.f2_n)
        t["release"].append(spec.release_n)
        for key, code in zip(("b_on", "l_on", "inv_at", "inv_delay"),
                             click.spec_codes(spec, period), strict=True):
            t[key].append(code)
        t["hz"].append(spec.drive_frequency_hz)
        t["group"].append(groups.setdefault((spec.controller, spec.fidelity, spec.open_loop),
                                            len(groups)))
        rows = click.setpoint_rows(spec)
        t["drive"].append(click.drive_table(rows))
        t["drive_open"].append(click.drive_table(device._open_loop_voltages(spec, rows)))
    out = {k: np.array(v, dtype=np.float64 if k in ("f1", "f2", "release", "hz", "drive",
                                                      "drive_open") else np.int64)
           for k, v in t.items()}
    out["groups"] = list(groups)
    return out
