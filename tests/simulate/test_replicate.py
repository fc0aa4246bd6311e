"""Replications (issue 4): the fast path gives the numbers of the per-trial code, replicate()
is deterministic whatever the workers, and its files and power are what the docs say."""

import json
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from psychoclick import seedtree
from psychoclick.device.force import (
    MARGIN_SD,
    force_ranges,
    force_samples,
    force_trace,
    read_bounds,
    segment_bounds,
    sensor_reading,
)
from psychoclick.device.press_model import PressArrays, PressModel
from psychoclick.device.simulated import SimulatedDevice, click
from psychoclick.device.tactile import (
    FEATURE_COLUMNS,
    TactileModel,
    features,
    recorded_traces,
    window_features,
)
from psychoclick.device.trial_spec import C0, C1, C2, Condition, TrialSpec
from psychoclick.experiment.design import DesignSettings
from psychoclick.experiment.study import participants, trial_draws
from psychoclick.simulate import replicate as rep
from psychoclick.simulate.calibration import build_bank, paper_study, replicate_seed, success_rates
from psychoclick.simulate.replicate import ReplicationResult, replicate, with_participants

T = 1e-4

# --- pins: numbers computed by the per-trial full path (SimulatedDevice.run_batch, one
# participant at a time), with the lateral-force model of the calibrated population, the
# features from the float32 traces a trial records (data format 3) ---

#: success rates (%) of replications 0-2 of paper_study() from seed 0, [C0, C1, C2] x P01..P10
PINNED_RATES = {
    0: [[70, 90, 90, 90, 100, 90, 100, 100, 100, 100],
        [80, 90, 100, 100, 100, 90, 90, 100, 90, 100],
        [30, 10, 40, 60, 0, 20, 30, 30, 0, 0]],
    1: [[100, 100, 100, 100, 100, 90, 100, 100, 90, 100],
        [90, 100, 100, 100, 100, 100, 100, 90, 90, 90],
        [10, 20, 50, 0, 20, 30, 40, 10, 20, 30]],
    2: [[100, 70, 100, 100, 100, 100, 70, 100, 100, 100],
        [100, 90, 100, 80, 70, 100, 100, 100, 100, 100],
        [40, 30, 30, 0, 0, 10, 40, 80, 10, 20]],
}
#: (replication, participant, trial): (effective events [onset at f1, change at f2] N,
#: answer uniform, condition index)
PINNED_TRIALS = {
    (0, 0, 0): ((0.0, 0.0), 0.38013186089609774, 0),
    (0, 0, 1): ((0.0, 0.023811839831372104), 0.4285842433433067, 2),
    (0, 3, 7): ((0.0, 0.02266893879725383), 0.7658708244741105, 2),
    (1, 5, 12): ((0.036389858940163174, 0.09166859390754853), 0.6207684192926269, 1),
    (2, 9, 29): ((0.0, 0.024590235763946467), 0.9833918927754525, 2),
    (2, 4, 17): ((0.0, 0.0), 0.12771403697147055, 0),
}
PINNED_STIM_SUM = 46.06117620000164  # replications 0-2, both events
PINNED_Z = [0.5365303118130409, -0.7991352447227672, 1.3469582195723004, 2.21346298624894]


@pytest.fixture(scope="module")
def bank3():
    return build_bank(paper_study(), 3, 0)


def test_pinned_replications(bank3):
    rates = success_rates(bank3, paper_study().population)
    for r, expected in PINNED_RATES.items():
        np.testing.assert_array_equal(rates[r].T, expected)
    for (r, p, k), (stim, u, cond) in PINNED_TRIALS.items():
        assert bank3.u[r, p, k] == u and bank3.cond[r, p, k] == cond
        assert bank3.stim_n[r, p, k].tolist() == pytest.approx(list(stim), rel=1e-12, abs=0)
    assert bank3.stim_n.sum() == pytest.approx(PINNED_STIM_SUM, rel=1e-12)
    assert bank3.z[0, 0].tolist() == PINNED_Z


def test_bank_independent_of_chunking(bank3):
    later = build_bank(paper_study(), 2, 0, start=1)
    for k in ("z", "stim_n", "u", "cond", "analysed"):
        np.testing.assert_array_equal(getattr(later, k), getattr(bank3, k)[1:])


# --- the compiled seed tree is numpy's, draw for draw ---

@pytest.mark.parametrize("seed", [0, 1, 2**32 - 1, 2**32, 2**63 - 1, 2**70 + 3, 8_460_148_000_123])
def test_trial_streams_equal_numpy(seed):
    keys = [(2, i, t) for i in (0, 3) for t in range(25)] + [(0, 4), (1, 9), (7,)]
    for key in keys:
        z, dseed, u = seedtree.trial_streams(seed, seedtree.keys_array([key]))
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))
        assert z[0].tolist() == rng.standard_normal(4).tolist()
        assert int(dseed[0]) == int(rng.integers(2**63))
        assert float(u[0]) == rng.random()


def test_child_normals_equal_numpy_including_rejections():
    seeds = np.array([0, 5, 2**32 - 1, 2**32, 2**63 - 1, 123456789123456789], dtype=np.int64)
    n = 20_000  # ~140 ziggurat rejections per stream, a few in the tail layer
    counts = np.full(seeds.size, n)
    offsets = np.arange(seeds.size) * n
    for child in range(3):
        out = np.empty(counts.sum())
        seedtree.child_normals(seeds, child, counts, offsets, 0.005, out)
        for j, s in enumerate(seeds):
            rng = np.random.default_rng(np.random.SeedSequence(int(s)).spawn(3)[child])
            np.testing.assert_array_equal(out[offsets[j]:offsets[j] + n],
                                          0.005 * rng.standard_normal(n))


def test_int_words_is_seedsequence_entropy():
    assert seedtree.int_words(0).tolist() == [0]
    assert seedtree.int_words(2**40 + 7).tolist() == [7, 2**8]
    with pytest.raises(ValueError):
        seedtree.int_words(-1)


# --- every compiled stage equals the scalar code it replaces ---

def _reference_trial_draws(study, participant):
    """trial_draws as it was written per trial, with numpy's SeedSequence."""
    from psychoclick.experiment.design import plan

    i = study.participant_index(participant.id)
    order_rng = np.random.default_rng(np.random.SeedSequence(study.seed, spawn_key=(1, i)))
    out = []
    for pt in plan(study.design, order_rng):
        rng = np.random.default_rng(np.random.SeedSequence(study.seed, spawn_key=(2, i, pt.trial_index)))
        press = study.population.press.press(participant.press, rng)
        out.append((pt, press, int(rng.integers(2**63)), float(rng.random())))
    return out


@pytest.mark.parametrize("design", [
    DesignSettings(conditions=("C0", "C1", "C2"), repetitions=3, practice=("C1", "C0")),
    DesignSettings(conditions=("C0", "C1", "C2"), repetitions=4, order="fullRandom", max_run=2),
])
def test_trial_draws_equal_per_trial_numpy(design):
    study = replace(paper_study(2**64 + 11), design=design)
    for person in participants(study):
        fast = trial_draws(study, person)
        ref = _reference_trial_draws(study, person)
        assert [(d.planned, d.press, d.device_seed, d.answer_u) for d in fast] == ref


def _presses(n, seed=0):
    rng = np.random.default_rng(seed)
    model = PressModel()
    out = [model.press(model.participant_typical(rng), rng) for _ in range(n)]
    # below f1, between f1 and f2, just above f2, no hold, a hard fast press
    out[:5] = [replace(out[0], peak_force_n=0.3), replace(out[1], peak_force_n=0.6),
               replace(out[2], peak_force_n=0.705), replace(out[3], hold_s=0.0),
               replace(out[4], peak_force_n=12.0, press_rate_n_s=60.0)]
    return out


def test_read_bounds_equal_the_scalar_scans():
    presses = _presses(60)
    arr = PressArrays.from_profiles(presses)
    for noise in (0.0, 0.005, 0.05):
        f2, rel = np.full(len(presses), 0.7), np.full(len(presses), 0.2)
        b = read_bounds(arr, f2, rel, noise, click.DEBOUNCE_SAMPLES, T)
        for j, p in enumerate(presses):
            k_rise, k_low, n = segment_bounds(p, 0.2, noise, T)
            rise = force_samples(p, 0, k_rise, T)
            past = np.flatnonzero(rise > 0.7 + MARGIN_SD * noise)
            k_need = k_rise if past.size == 0 else min(int(past[0]) + 3, k_rise)
            low = force_samples(p, k_low, n, T)
            below = np.flatnonzero(low < 0.2 - MARGIN_SD * noise)
            k_stop = low.size if below.size == 0 else min(int(below[0]) + 3, low.size)
            assert b[j].tolist() == [n, k_rise, k_low, k_need, k_stop]
    out = np.zeros(300)
    force_ranges(arr, np.array([5, 6]), np.array([0, 4000]), np.array([100, 200]),
                 np.array([0, 100]), out, T)
    np.testing.assert_array_equal(out[:100], force_samples(presses[5], 0, 100, T))
    np.testing.assert_array_equal(out[100:], force_samples(presses[6], 4000, 4200, T))


def _reference_events(x, f1, f2, release, d=click.DEBOUNCE_SAMPLES):
    """The threshold logic as docs/wire-protocol.md section 4 states it, sample by sample."""
    def first_run(past, start):
        run = 0
        for k in range(start, len(x)):
            run = run + 1 if past(x[k]) else 0
            if run >= d:
                return k
        return -1

    k1 = first_run(lambda v: v > f1, 0)
    if k1 < 0:
        return [-1, -1, -1], ("no_f1", "no_f2")
    released = first_run(lambda v: v < release, k1 + 1)
    k2 = first_run(lambda v: v > f2, k1)
    if k2 >= 0 and 0 <= released < k2:
        k2 = -1  # released before f2
    kr = first_run(lambda v: v < release, (k2 if k2 >= 0 else k1) + 1)
    return [k1, k2, kr], (("no_f2",) if k2 < 0 else ()) + (("no_release",) if kr < 0 else ())


def test_detect_events_follow_the_documented_logic():
    """The click logic (one implementation: detect_events is detect_events_batch on one
    trace) against the rule written plainly, on noisy presses and on traces that dip below
    the release threshold before f2."""
    presses = _presses(40, seed=3)
    traces = [sensor_reading(force_trace(p, sample_period_s=T), p, 0.05, s, 0.2, T)
              for s, p in enumerate(presses)]
    traces += [np.r_[np.zeros(10), np.full(5, 0.5), np.zeros(5), np.full(10, 0.8)],
               np.r_[np.full(3, 0.5), np.full(3, 0.75), np.zeros(4)], np.zeros(1)]
    flat = np.concatenate(traces)
    lengths = np.array([t.size for t in traces])
    offsets = np.r_[0, np.cumsum(lengths)[:-1]]
    n = len(traces)
    got = click.detect_events_batch(flat, offsets, lengths, f1_n=np.full(n, 0.4),
                                    f2_n=np.full(n, 0.7), release_n=np.full(n, 0.2))
    for t, row in zip(traces, got, strict=True):
        ks, flags = _reference_events(t, 0.4, 0.7, 0.2)
        assert row[:3].tolist() == ks and click.flags_from_bits(int(row[3])) == flags
        ev = click.detect_events(t, f1_n=0.4, f2_n=0.7, release_n=0.2)
        assert [-1 if k is None else k for k in (ev.k_f1, ev.k_f2, ev.k_release)] == ks


def test_drive_commands_follow_the_documented_program():
    """The drive (one implementation: drive_commands is drive_windows + fill_drive on one
    trial) against the condition program written plainly: a mode is driven at its set-point
    from its switch-on event until the release, U_B inverted from the inversion sample
    (its event + the delay) while bending is on; else 0 and off."""
    late = Condition(name="late", bending_on="f1", longitudinal_on="f1", invert_bending_at="f2")
    conds = [C0, C1, C2, late, Condition(name="L", longitudinal_on="f2"),
             Condition(name="B1", bending_on="f1")]
    events = [click.ClickEvents(k_f1=a, k_f2=b, k_release=c, flags=())
              for a, b, c in ((100, 300, 900), (100, None, 250), (None, None, None),
                              (100, 300, 320), (5, 8, None))]
    n = 420
    k = np.arange(n)
    for cond in conds:
        for delay in (0.0, 0.003):
            spec = TrialSpec(condition=cond, inversion_delay_s=delay, ellipse_phase_deg=60)
            ub, ul = spec.bending_setpoint, spec.longitudinal_setpoint
            for ev in events:
                at = {"f1": ev.k_f1, "f2": ev.k_f2, "never": None}
                end = ev.k_release if ev.k_release is not None else n

                def on(event, end=end):
                    return np.zeros(n, bool) if event is None else (event <= k) & (k < end)

                on_b, on_l = on(at[cond.bending_on]), on(at[cond.longitudinal_on])
                inv = at[cond.invert_bending_at]
                inverted = np.zeros(n, bool) if inv is None or cond.bending_on == "never" \
                    else on_b & (k >= inv + round(delay / T))
                sign = np.where(inverted, -1.0, 1.0)
                want = np.stack([np.where(on_b, sign * ub.real, 0.0),
                                 np.where(on_b, sign * ub.imag, 0.0),
                                 np.where(on_l, ul.real, 0.0), np.where(on_l, ul.imag, 0.0)], 1)
                cmd, en = click.drive_commands(spec, ev, n, T)
                np.testing.assert_array_equal(en, np.stack([on_b, on_l], 1))
                np.testing.assert_array_equal(cmd, want)
                # the feature path simulates from one sample before the first drive sample
                win = click.drive_windows(*(np.array([-1 if x is None else x]) for x in (
                    ev.k_f1, ev.k_f2, ev.k_release)), np.array([n]),
                    *(np.array([c]) for c in click.spec_codes(spec, T)))
                driven = np.flatnonzero(on_b | on_l)
                assert win[0, 4] == (max(int(driven[0]) - 1, 0) if driven.size else n)


def test_window_features_equal_features():
    rng = np.random.default_rng(2)
    model = TactileModel()
    n, start = 400, 150
    u = np.zeros((n, 4))
    u[start:] = rng.normal(0, 0.3, (n - start, 4))
    force = rng.uniform(0.3, 1.0, n)
    for k1, k2 in ((160, 280), (160, None), (None, None), (390, None)):
        # what a trial records: float32 friction and stimulus, from float32 velocities
        mu, stim = recorded_traces(u, force, 34_200.0, model)
        mu[:start], stim[:start] = model.mu0, 0.0
        ref = features(mu, stim, k1, k2, T, model)
        got = window_features(u[None, start:], force[None, start:], np.array([34_200.0]),
                              np.array([start]), np.array([n]), np.array([k1 or -1]),
                              np.array([-1 if k2 is None else k2]), T, model)[0]
        assert [getattr(ref, c) for c in FEATURE_COLUMNS] == got.tolist()


def test_feature_arrays_equal_run_batch_for_a_study():
    """The array path the replications use, on a study's own draws (incl. practice)."""
    study = paper_study(5, practice=True)
    dev = SimulatedDevice()
    dev.reset(seed=0)
    people = participants(study)[:2]
    draws = [d for p in people for d in trial_draws(study, p)]
    full = dev.run_batch([d.spec for d in draws], [d.press for d in draws],
                         [d.device_seed for d in draws])
    fast = dev.run_features([d.spec for d in draws], [d.press for d in draws],
                            [d.device_seed for d in draws])
    for a, b in zip(full, fast, strict=True):
        assert a.events == b.events and a.features == b.features


# --- replicate(): determinism, files, power ---

def test_replicate_is_deterministic_and_independent_of_workers():
    study = paper_study()
    a = replicate(study, 12, 3, workers=1)
    b = replicate(study, 12, 3, workers=2)
    c = replicate(study, 12, 3, workers=1)
    assert isinstance(a, ReplicationResult)
    pd.testing.assert_frame_equal(a.table, b.table)
    pd.testing.assert_frame_equal(a.table, c.table)
    assert a.summary == b.summary
    assert a.table["seed"].tolist() == [replicate_seed(3, r) for r in range(12)]
    assert not a.table.equals(replicate(study, 12, 4, workers=1).table)


def test_replicate_participants_option():
    study = paper_study()
    res = replicate(study, 4, 1, participants=14, workers=1)
    assert res.summary["participants"] == 14
    st = with_participants(study, 14)
    assert st.participant_ids[:10] == study.participant_ids and len(set(st.participant_ids)) == 14
    # the first ten participants are the same people as in the 10-participant study
    assert participants(st)[:10] == participants(study)
    with pytest.raises(Exception, match="participants"):
        replicate(study, 2, 1, participants=1)


def test_replicate_cli_files(tmp_path):
    from psychoclick.cli.main import main

    assert main(["replicate", "protocols/paper.yaml", "--replicates", "16", "--seed", "5",
                 "--workers", "2", "--out", str(tmp_path)]) == 0
    table = pd.read_csv(tmp_path / "replicates.csv")
    stats = [f"{c}_{s}_pct" for c in ("C0", "C1", "C2") for s in ("median", "std", "mean")]
    assert list(table.columns) == ["replicate", "seed", *stats, "p_C1_vs_C2"]
    assert len(table) == 16 and table["replicate"].tolist() == list(range(16))
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert {"study", "replicates", "participants", "seed", "statistics", "test"} <= set(summary)
    assert set(summary["statistics"]) == set(stats)
    for q in summary["statistics"].values():
        assert {"q05", "q50", "q95", "mean", "reference", "percentile"} == set(q)
        assert q["q05"] <= q["q50"] <= q["q95"]
    # the protocol's reference table (Table 1) is placed among the replications
    assert summary["statistics"]["C1_mean_pct"]["reference"] == 95.0
    assert 0 <= summary["statistics"]["C2_std_pct"]["percentile"] <= 100
    assert summary["statistics"]["C0_mean_pct"]["reference"] is None
    assert summary["test"]["conditions"] == ["C1", "C2"] and summary["test"]["alpha"] == 0.05
    assert 0 <= summary["test"]["power"] <= 1
    assert summary["test"]["power"] == np.mean(table["p_C1_vs_C2"] < 0.05)


def test_power_of_the_paper_test_is_high():
    res = replicate(paper_study(), 100, 11, workers=2)
    p = res.table["p_C1_vs_C2"]
    assert ((p > 0) & (p <= 1)).all()
    assert 0.8 < res.summary["test"]["power"] <= 1.0


def test_tested_pair_skips_catch_conditions():
    study = paper_study()
    assert rep.tested_pair(study) == ("C1", "C2")
    only = replace(study, conditions={"C0": study.conditions["C0"], "C1": study.conditions["C1"]},
                   design=replace(study.design, conditions=("C0", "C1")))
    assert rep.tested_pair(only) is None
    res = replicate(only, 3, 0, workers=1)
    assert res.summary["test"] is None and "p_C1_vs_C2" not in res.table


def test_paired_test_matches_wilcoxon():
    from scipy.stats import wilcoxon

    from psychoclick.simulate.replicate import paired_test

    a = np.array([100, 90, 100, 80, 100, 70, 100, 90, 60, 100.0])
    b = np.array([30, 20, 50, 10, 0, 40, 20, 30, 10, 20.0])
    assert paired_test(a, b) == pytest.approx(wilcoxon(a - b, method="exact").pvalue)
    assert paired_test(a, a) == 1.0


def test_feature_path_seed_range():
    """Device seeds up to 2^64 - 1 give run_batch's numbers; others are refused."""
    from psychoclick.device.press_model import PressProfile
    from psychoclick.errors import DeviceError

    press = PressProfile(peak_force_n=1.5, press_rate_n_s=5.0, hold_s=0.3, release_rate_n_s=8.0)
    dev = SimulatedDevice()
    dev.reset(seed=0)
    spec = TrialSpec(condition=C1)
    for seed in (0, 2**32, 2**63 + 5, 2**64 - 1):
        a = dev.run_batch([spec], [press], [seed])[0]
        b = dev.run_features([spec], [press], [seed])[0]
        assert a.events == b.events and a.features == b.features and b.seed == seed
    for seed in (-1, 2**64):
        with pytest.raises(DeviceError, match="seed"):
            dev.run_features([spec], [press], [seed])


def test_replications_run_on_the_protocols_plate(tmp_path):
    """The replication paths simulate the protocol's device, not the paper's plate."""
    from pathlib import Path

    from psychoclick.experiment.protocol import load_protocol
    from psychoclick.physics.plate import PlateParameters, save_plate
    from psychoclick.simulate.calibration import build_bank

    # a lighter bending mode (same resonance, bandwidth and gain): the finger's damping
    # weighs twice as much against the plate's own. (A gain alone would not do: the PI is
    # tuned on the protocol's plate, which makes the closed loop independent of the gain
    # to 1e-13 m/s, below the float32 traces' resolution.)
    plate = PlateParameters()
    weak = replace(plate, bending=replace(plate.bending,
                                          modal_mass_kg=plate.bending.modal_mass_kg * 0.5))
    save_plate(weak, tmp_path / "weak.yaml")
    root = Path(__file__).resolve().parents[2]
    text = (root / "protocols" / "paper.yaml").read_text().replace(
        "  drive_frequency_hz: 34200\n", "  plate: weak.yaml\n  drive_frequency_hz: 34200\n")
    (tmp_path / "p.yaml").write_text(text)
    study = load_protocol(tmp_path / "p.yaml").study()
    assert study.plate == weak and study.simulated_device().plate == weak
    paper = load_protocol(root / "protocols" / "paper.yaml").study()
    a, b = build_bank(study, 2, seed=1), build_bank(paper, 2, seed=1)
    assert not np.array_equal(a.stim_n, b.stim_n)  # a different plate, a different stimulus
