"""The emulated trial: a CONFIGURE as a TrialSpec, the trial simulated by SimulatedDevice
and turned into wire records, its summary, and a set-point changed while it streams."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from psychoclick.device import click, ranges, wire
from psychoclick.device.force import n_samples
from psychoclick.device.press_model import PressModel, PressProfile
from psychoclick.device.ranges import Unsupported
from psychoclick.device.simulated import SimulatedDevice
from psychoclick.device.trial_spec import Condition, TrialSpec
from psychoclick.physics.controller import SAMPLE_PERIOD_S, ControllerSettings
from psychoclick.physics.finger import FingerLoad
from psychoclick.physics.loop import simulate
from psychoclick.physics.plate import PlateParameters

THRESHOLDS = ("f1", "f2", "never")
#: what the emulator advertises: it is a simulation, takes live set-points, drives open
#: loop and streams the set-points
CAPABILITIES = (wire.CAP_SIMULATION | wire.CAP_LIVE_SETPOINT | wire.CAP_OPEN_LOOP
                | wire.CAP_SETPOINT_CHANNEL)


@dataclass(kw_only=True, eq=False)
class StreamedTrial:
    """A trial being streamed: the simulated traces and how far they went out."""

    trial_id: int
    spec: TrialSpec
    device: SimulatedDevice
    events: click.ClickEvents
    force_true_n: np.ndarray
    setpoints_m_s: np.ndarray
    records: np.ndarray  # (ceil(n / stride), width) float32, what goes on the wire
    n: int  # device samples streamed
    stride: int
    per_frame: int
    channels: int
    end_reason: int
    pending_events: list[tuple[int, int]]  # (sample, kind), in order
    sent_events: dict[int, int] = field(default_factory=dict)
    pos: int = 0  # next record to send
    t0: float = 0.0
    busy_s: float = 0.0
    busy_max_s: float = 0.0
    late_max_s: float = 0.0
    overruns: int = 0

    @property
    def done(self) -> bool:
        return self.pos >= self.records.shape[0]


def press_of(sim: wire.SimTrial) -> PressProfile:
    """The press of a SIM_TRIAL (ParameterError outside docs/wire-protocol.md's ranges)."""
    ranges.check_sim_trial(sim)
    return PressProfile(peak_force_n=sim.peak_force_n, press_rate_n_s=sim.press_rate_n_s,
                        hold_s=sim.hold_s, release_rate_n_s=sim.release_rate_n_s)


def check_setpoint(sp: wire.Setpoint) -> None:
    """A SETPOINT the emulator can apply: in range (bad_value), U_L on +d (unsupported)."""
    ranges.check_setpoint(sp)
    _longitudinal_on_d(sp)


def _longitudinal_on_d(msg) -> None:
    # TrialSpec puts U_L on the d axis: a q component (or -d) cannot be emulated
    if msg.u_lq_m_s != 0 or msg.u_ld_m_s < 0:
        raise Unsupported(f"the emulator drives U_L on +d only (got U_Ld={msg.u_ld_m_s}, "
                          f"U_Lq={msg.u_lq_m_s})")


def spec_from_config(cfg: wire.Configure, plate: PlateParameters = PlateParameters()
                     ) -> TrialSpec:
    """The TrialSpec the emulator runs for a CONFIGURE: ParameterError (ERROR bad_value)
    outside docs/wire-protocol.md's ranges (:func:`psychoclick.device.ranges.check_configure`,
    the drive frequency within ``plate``'s band), Unsupported for what the emulator cannot
    run.

    U_B = |U_B| at its own phase reproduces TrialSpec.bending_setpoint (exactly at 90 deg);
    TrialSpec puts U_L on the d axis, so a q component of U_L is refused."""
    ranges.check_configure(cfg, band_hz=plate.band_hz(), sample_rate_hz=round(1 / SAMPLE_PERIOD_S),
                           capabilities=CAPABILITIES)
    if cfg.debounce_samples != click.DEBOUNCE_SAMPLES:
        raise Unsupported(f"the emulator debounces over {click.DEBOUNCE_SAMPLES} samples "
                          f"(got debounce_samples={cfg.debounce_samples})")
    _longitudinal_on_d(cfg)
    f = cfg.controller_flags
    controller = ControllerSettings(
        response_time_s=cfg.response_time_s, sample_period_s=SAMPLE_PERIOD_S,
        voltage_limit_v=cfg.voltage_limit_v, decoupling=bool(f & wire.FLAG_DECOUPLING),
        load_compensation=bool(f & wire.FLAG_LOAD_COMPENSATION),
        computation_delay=bool(f & wire.FLAG_COMPUTATION_DELAY),
        anti_windup=bool(f & wire.FLAG_ANTI_WINDUP))
    condition = Condition(name="wire", bending_on=THRESHOLDS[cfg.bending_on],
                          longitudinal_on=THRESHOLDS[cfg.longitudinal_on],
                          invert_bending_at=THRESHOLDS[cfg.invert_bending_at])
    return TrialSpec(
        condition=condition, u_b_m_s=math.hypot(cfg.u_bd_m_s, cfg.u_bq_m_s),
        ellipse_phase_deg=math.degrees(math.atan2(cfg.u_bq_m_s, cfg.u_bd_m_s)),
        u_l_m_s=cfg.u_ld_m_s, f1_n=cfg.f1_n, f2_n=cfg.f2_n, release_n=cfg.release_n,
        inversion_delay_s=cfg.inversion_delay_samples * SAMPLE_PERIOD_S,
        drive_frequency_hz=cfg.drive_frequency_hz, controller=controller,
        open_loop=bool(f & wire.FLAG_OPEN_LOOP))


def compute_trial(trial_id: int, cfg: wire.Configure, spec: TrialSpec,
                  sim: wire.SimTrial | None, plate: PlateParameters,
                  rng: np.random.Generator) -> StreamedTrial:
    """Simulate the configured trial (with the host's seed and press if given, else a
    typical press of the press model) and lay it out as the configured records."""
    if sim is not None:
        seed, press = sim.seed, press_of(sim)
        spec = replace(spec, fidelity=wire.FIDELITIES[sim.fidelity])
    else:  # nobody said how the emulated finger presses: a typical press of the model
        pm = PressModel()
        seed = int(rng.integers(2**63))
        press = pm.press(pm.participant_typical(rng), rng)
    # the in-process simulation's finger is both the load and the controller's model
    finger = FingerLoad(bending_damping_n_s_m_at_1n=cfg.finger_bending_n_s_m_at_1n,
                        longitudinal_damping_n_s_m_at_1n=cfg.finger_longitudinal_n_s_m_at_1n,
                        force_exponent=cfg.finger_force_exponent)
    device = SimulatedDevice(plate=plate, finger=finger)
    # the press is simulated only up to the trial's longest end: an hour's hold costs no
    # more than max_samples (at most the device's cap), and the cut is the whole trial's
    # first samples (SimulatedDevice.run_batch)
    max_n = ranges.effective_max_samples(cfg.max_samples)
    r = device.run_trial(spec, press, seed=seed, max_samples=max_n)
    k = {name: None if t is None else int(round(t / SAMPLE_PERIOD_S))
         for name, t in (("k_f1", r.events.t_f1_s), ("k_f2", r.events.t_f2_s),
                         ("k_release", r.events.t_release_s))}
    # the trial ends when the emulated press is over, or tail_samples after the release,
    # or after max_samples, whichever comes first
    n, end_reason = r.force_n.size, wire.END_PRESS_OVER
    if n_samples(press, SAMPLE_PERIOD_S) > max_n:
        end_reason = wire.END_MAX_SAMPLES  # cut before the press was over
    if k["k_release"] is not None and cfg.tail_samples != wire.NO_LIMIT:
        # n_samples = k_release + 1 + tail_samples: the release sample, then the tail
        if k["k_release"] + 1 + cfg.tail_samples < n:
            n, end_reason = k["k_release"] + 1 + cfg.tail_samples, wire.END_RELEASED
    pending = sorted((v, kind) for kind, v in ((wire.EV_F1, k["k_f1"]), (wire.EV_F2, k["k_f2"]),
                                               (wire.EV_RELEASE, k["k_release"]))
                     if v is not None and v < n)
    columns = {wire.CH_FORCE: r.force_n[:, None], wire.CH_VELOCITY: r.u_m_s,
               wire.CH_VOLTAGE: r.v_v, wire.CH_SETPOINT: r.setpoints_m_s,
               wire.CH_TRUE_FORCE: r.force_true_n[:, None]}
    d = cfg.decimation
    records = np.ascontiguousarray(np.hstack(
        [columns[bit][:n:d] for bit in wire.CHANNEL_WIDTHS if cfg.channels & bit]), dtype="<f4")
    return StreamedTrial(
        trial_id=trial_id, spec=spec, device=device,
        events=click.ClickEvents(**k, flags=r.events.flags), force_true_n=r.force_true_n,
        setpoints_m_s=r.setpoints_m_s.copy(), records=records, n=n, stride=d,
        channels=cfg.channels, per_frame=min(cfg.samples_per_frame,
                                             wire.max_samples_per_frame(cfg.channels)),
        end_reason=end_reason, pending_events=pending)


def summary(tr: StreamedTrial, end_reason: int) -> wire.Summary:
    """The SUMMARY of what streamed: its samples, the events sent and their flags (as
    click.detect_events sets them: no f1 means no_f1 and no_f2 only; for a whole trial,
    the simulation's own flags)."""
    n = tr.n if tr.done else ((tr.pos - 1) * tr.stride + 1 if tr.pos else 0)
    bits, sent = dict(click.FLAG_BITS), tr.sent_events
    if wire.EV_F1 not in sent:
        flags = bits["no_f1"] | bits["no_f2"]
    else:
        flags = ((bits["no_f2"] if wire.EV_F2 not in sent else 0)
                 | (bits["no_release"] if wire.EV_RELEASE not in sent else 0))
    return wire.Summary(
        trial_id=tr.trial_id, n_samples=n, k_f1=sent.get(wire.EV_F1, -1),
        k_f2=sent.get(wire.EV_F2, -1), k_release=sent.get(wire.EV_RELEASE, -1), flags=flags,
        end_reason=end_reason, overruns=tr.overruns,
        busy_mean_us=1e6 * tr.busy_s / max(n, 1), busy_max_us=1e6 * tr.busy_max_s,
        late_max_us=1e6 * tr.late_max_s)


def apply_setpoint(tr: StreamedTrial, spec: TrialSpec, k: int) -> None:
    """New set-points (``spec``'s) from sample k on: the trial simulated again with them
    from k (the loop is causal: the samples before k do not change), its records from k
    replaced. Closed loop only."""
    n_full = tr.force_true_n.size
    cmd_new, enable = click.drive_commands(spec, tr.events, n_full, SAMPLE_PERIOD_S)
    tr.setpoints_m_s[k:] = cmd_new[k:]
    dev = tr.device
    res = simulate(dev.plate, tr.setpoints_m_s, enable=enable, force_n=tr.force_true_n,
                   drive_frequency_hz=tr.spec.drive_frequency_hz, settings=tr.spec.controller,
                   finger=dev.finger, fidelity=tr.spec.fidelity, parallel=False)
    columns = {wire.CH_VELOCITY: res.u_m_s[0], wire.CH_VOLTAGE: res.v_v[0],
               wire.CH_SETPOINT: tr.setpoints_m_s}
    r0 = -(-k // tr.stride)  # the first record at or after sample k
    for bit, cols in wire.channel_columns(tr.channels).items():
        if bit in columns:
            tr.records[r0:, cols] = columns[bit][r0 * tr.stride:tr.n:tr.stride]
    tr.spec = replace(spec, fidelity=tr.spec.fidelity)
