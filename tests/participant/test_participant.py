"""The participant model (paper-notes section 6): what the physics implies for the answers,
the psychometric function's invariants, and the population file."""

from dataclasses import replace

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from psychoclick.device.press_model import PressModel, PressProfile
from psychoclick.device.simulated import SimulatedDevice
from psychoclick.device.tactile import TactileFeatures
from psychoclick.device.trial_spec import C1, C2, CONTROLLERS, TrialSpec
from psychoclick.errors import ParameterError
from psychoclick.experiment.study import participants
from psychoclick.participant.model import (
    EVENTS,
    Participant,
    effective_stimulus_n,
    event_stimuli_n,
    p_yes,
    p_yes_events,
)
from psychoclick.participant.population import (
    PAPER_POPULATION_FILE,
    Population,
    load_population,
    paper_population,
    population_from_dict,
    save_population,
)
from psychoclick.physics.finger import FingerLoad
from psychoclick.simulate.calibration import (
    answers,
    build_bank,
    paper_study,
    replicate_seed,
    success_rates,
)
from psychoclick.simulate.study_table import simulate_study

POP = paper_population()


@pytest.fixture(scope="module")
def presses():
    """A few ordinary presses (all past f2) with their sensor seeds."""
    model = PressModel()
    rng = np.random.default_rng(3)
    out = []
    while len(out) < 8:
        p = model.press(model.participant_typical(rng), rng)
        if p.peak_force_n > 0.9:
            out.append(p)
    return out, list(range(len(out)))


def events(presses, spec, device=None):
    """(n, 2) effective events (onset at f1, change at f2; N) of the presses."""
    dev = device or SimulatedDevice()
    dev.reset(seed=0)
    ps, seeds = presses
    res = dev.run_features([spec] * len(ps), ps, seeds)
    return event_stimuli_n(lambda name: np.array([getattr(r.features, name) for r in res]),
                           POP.integration_time_s)


def stimulus(presses, spec, device=None):
    """Mean effective change at f2 (N) and the median participant's mean P(yes) (every
    event) over presses."""
    ev = events(presses, spec, device)
    p = p_yes_events(ev, POP.threshold_median_n, POP.width_median, POP.false_alarm_mean,
                     POP.lapse_mean)
    return float(ev[:, 1].mean()), float(p.mean())


# --- what the physics implies ---

def test_detection_rises_with_setpoint_amplitude(presses):
    """A larger ellipse gives a larger reversal step (F_lat ~ mu0 F_N s(A)), hence more
    detections; s saturates once the pulp lifts off each cycle (A_s = 0.3 um), so from
    ~0.2 m/s on the step stays flat instead of growing: within 0.5 % in size, and within 3 %
    in effect, because under the paper's PI the reversal's 10-90 % time grows a little with
    the amplitude (1.8 ms at 0.2 m/s, 2.2 ms at 0.4 m/s)."""
    levels = [0.02, 0.05, 0.1, 0.2, 0.3, 0.4]
    s, p = zip(*(stimulus(presses, TrialSpec(condition=C1, u_b_m_s=u, u_l_m_s=u))
                 for u in levels), strict=True)
    assert all(np.diff(s[:4]) > 0) and all(np.diff(p[:4]) > 0), (s, p)
    assert min(s[3:]) >= 0.97 * max(s) and max(s[3:]) <= 1.005 * s[3], s
    assert s[-1] > 2 * s[0] and p[-1] > p[0] + 0.2


def test_equal_amplitudes_are_best_at_the_papers_level(presses):
    """At the paper's U_L = 0.3 m/s, U_B = U_L is the best U_B (within 0.5 %: the optimum is
    flat between 0.9 and 1.1 U_L) and clearly better than unequal ellipses (the ellipse
    factor 2 U_B U_L / (U_B^2 + U_L^2) is 1 at equality; the amplitude term is saturated).
    On psychoclick's controller, whose decoupled loop reaches the set-points in 2 ms, so that
    the step is the tactile model's: under the paper's PI the cross-coupled transient of the
    reversal overshoots, and U_B = 1.5 U_L is then ~5 % more effective than equality."""
    ul = 0.3
    ratios = [1 / 3, 0.5, 0.75, 0.9, 1.0, 1.1, 1.5, 2.0]
    s = {r: stimulus(presses, TrialSpec(condition=C1, u_b_m_s=r * ul, u_l_m_s=ul,
                                        controller=CONTROLLERS["psychoclick"]))[0]
         for r in ratios}
    assert s[1.0] >= 0.995 * max(s.values()), s
    for r in (1 / 3, 0.5, 2.0):
        assert s[r] < 0.95 * s[1.0], s


def test_detection_falls_open_loop_under_a_heavy_finger(presses):
    """Open loop the finger's damping shrinks the vibration, hence the click; the closed
    loop holds it. psychoclick's controller (load compensation) holds the step within 2 %;
    the paper's PI holds the set-points too but reaches them more slowly under the heavy
    finger (its zero no longer cancels the loaded plate's pole), so its click weakens."""
    heavy = SimulatedDevice(finger=FingerLoad(bending_damping_n_s_m_at_1n=30.0))
    normal = SimulatedDevice()
    ours = CONTROLLERS["psychoclick"]
    ours_heavy = stimulus(presses, TrialSpec(condition=C1, controller=ours), heavy)
    ours_normal = stimulus(presses, TrialSpec(condition=C1, controller=ours), normal)
    paper_heavy = stimulus(presses, TrialSpec(condition=C1), heavy)
    paper_normal = stimulus(presses, TrialSpec(condition=C1), normal)
    open_heavy = stimulus(presses, TrialSpec(condition=C1, open_loop=True), heavy)
    open_normal = stimulus(presses, TrialSpec(condition=C1, open_loop=True), normal)
    assert ours_heavy[0] == pytest.approx(ours_normal[0], rel=0.02)
    # the paper's slower (2 ms, 10-90 %) reversal is a less effective step even unloaded
    assert paper_heavy[0] < paper_normal[0] < ours_normal[0]
    # open loop the heavy finger shrinks the click; either closed loop holds most of it
    assert open_heavy[0] < 0.5 * open_normal[0] and open_heavy[1] < open_normal[1] - 0.2
    assert open_heavy[1] < paper_heavy[1] - 0.2 and paper_heavy[1] < ours_heavy[1]


@pytest.fixture(scope="module")
def matched(presses):
    """The same presses under C1 and under C2: effective events (n, 2; N)."""
    return {c.name: events(presses, TrialSpec(condition=c)) for c in (C1, C2)}


# false-alarm and lapse means up to 0.15 (larger means make C2 and C1 indistinguishable
# for some draws: every answer a guess or a lapse)
populations = st.builds(
    Population,
    threshold_median_n=st.floats(0.01, 0.1), threshold_log_sd=st.floats(0.0, 0.8),
    width_median=st.floats(0.2, 1.0), width_log_sd=st.floats(0.0, 0.4),
    false_alarm_mean=st.floats(0.01, 0.15), lapse_mean=st.floats(0.01, 0.15),
    integration_time_s=st.just(POP.integration_time_s))


@settings(max_examples=25, deadline=None)
@given(pop=populations, seed=st.integers(0, 2**32))
def test_c2_below_c1_in_every_population(matched, pop, seed):
    """Bending alone (a friction drop) is a smaller tangential change than the reversal, and
    C2 has no event at f1 where C1 switches on, for every press: every participant of every
    population says yes to C1 at least as often."""
    assert np.all(matched["C2"][:, 1] < matched["C1"][:, 1])
    assert np.all(matched["C2"][:, 0] == 0) and np.all(matched["C1"][:, 0] > 0)
    people = pop.draw([f"P{i}" for i in range(8)],
                      np.random.SeedSequence(seed).spawn(8))
    p1 = np.array([p_yes_events(matched["C1"], q.threshold_n, q.width, q.false_alarm,
                                q.lapse).mean() for q in people])
    p2 = np.array([p_yes_events(matched["C2"], q.threshold_n, q.width, q.false_alarm,
                                q.lapse).mean() for q in people])
    assert np.all(p2 <= p1) and p2.mean() < p1.mean()


def test_c2_below_c1_in_simulated_studies():
    bank = build_bank(paper_study(), 4, 21)
    for pop in (POP, Population(), replace(POP, threshold_median_n=0.02, width_median=0.9),
                replace(POP, threshold_median_n=0.06, false_alarm_mean=0.2, lapse_mean=0.1)):
        rates = success_rates(bank, pop)
        c = list(bank.conditions)
        assert rates[..., c.index("C2")].mean() < rates[..., c.index("C1")].mean()


ZERO = TactileFeatures(lateral_step_n=0.0, lateral_step_duration_s=0.0, lateral_step_rate_n_s=0.0,
                      friction_drop=0.0, max_friction_drop=0.0, onset_step_n=0.0,
                      onset_step_duration_s=0.0, t_stimulus_s=None)


def test_c0_yes_rate_is_the_false_alarm_rate():
    """A catch trial has no stimulus: P(yes) is exactly g, and the observed yes-rate is it."""
    study = paper_study()
    bank = build_bank(study, 20, 5)
    c0 = bank.cond == list(bank.conditions).index("C0")
    assert np.all(bank.stim_n[c0] == 0)
    p, yes = answers(bank, study.population)
    for r in range(3):
        for i, q in enumerate(participants(replace(study, seed=replicate_seed(5, r)))):
            assert q.p_yes(ZERO) == q.false_alarm
            np.testing.assert_allclose(p[r, i][c0[r, i]], q.false_alarm, rtol=1e-12)
    g = p[c0]
    assert abs(yes[c0].mean() - g.mean()) < 4 * np.sqrt(g.mean() * (1 - g.mean()) / g.size)


# --- the psychometric function ---

def _participant(fa, la, thr=0.03, width=0.5):
    press = PressProfile(peak_force_n=1.5, press_rate_n_s=5.0, hold_s=0.3, release_rate_n_s=8.0)
    return Participant(id="P", threshold_n=thr, width=width, false_alarm=fa, lapse=la,
                       integration_time_s=0.01, press=press)


rates_ = st.floats(0.0, 0.45)
sizes = st.floats(0.0, 10.0, allow_subnormal=False)


@settings(max_examples=200, deadline=None)
@given(fa=rates_, la=rates_, thr=st.floats(1e-3, 1.0), width=st.floats(0.05, 3.0),
       s1=sizes, s2=sizes, dur=st.floats(0.0, 0.05))
def test_p_yes_bounded_and_monotone(fa, la, thr, width, s1, s2, dur):
    q = _participant(fa, la, thr, width)
    lo, hi = sorted((s1, s2))

    def feats(s):
        return TactileFeatures(lateral_step_n=s, lateral_step_duration_s=dur,
                               lateral_step_rate_n_s=0.0, friction_drop=0.0,
                               max_friction_drop=0.0, onset_step_n=0.0,
                               onset_step_duration_s=0.0, t_stimulus_s=None)

    p_lo, p_hi = q.p_yes(feats(lo)), q.p_yes(feats(hi))
    assert fa <= p_lo <= p_hi <= 1 - la + 1e-15
    # the array form is the same function
    arr = p_yes(np.array([lo, hi]) / (1 + dur / 0.01), thr, width, fa, la)
    np.testing.assert_allclose(arr, [p_lo, p_hi], rtol=1e-12, atol=1e-15)


@settings(max_examples=100, deadline=None)
@given(step=st.floats(1e-4, 1.0), d1=st.floats(0.0, 0.05), d2=st.floats(0.0, 0.05))
def test_a_sharper_step_feels_larger(step, d1, d2):
    fast, slow = sorted((d1, d2))
    s = effective_stimulus_n([step, step], [fast, slow], 0.01)
    assert s[0] >= s[1]


@settings(max_examples=200, deadline=None)
@given(fa=rates_, la=rates_, thr=st.floats(1e-3, 1.0), width=st.floats(0.05, 3.0),
       e=st.lists(sizes, min_size=1, max_size=3), extra=sizes)
def test_probability_summation_over_events(fa, la, thr, width, e, extra):
    """P(yes) of several events: one event is p_yes; no event gives g; the order does not
    matter; an extra event never lowers it, and it is at least the best single event's and
    1 - g - l bounds it; the detections combine as independent ones."""
    ev = np.array(e)
    p = p_yes_events(ev, thr, width, fa, la)
    single = p_yes(ev, thr, width, fa, la)
    # 1 - (1 - d) rounds: equal to 1e-15 absolute
    np.testing.assert_allclose(p_yes_events(ev[:1], thr, width, fa, la), single[0], rtol=1e-12,
                               atol=1e-15)
    assert p_yes_events(np.zeros(3), thr, width, fa, la) == fa
    np.testing.assert_allclose(p_yes_events(ev[::-1], thr, width, fa, la), p, rtol=1e-12,
                               atol=1e-15)
    assert p_yes_events(np.r_[ev, extra], thr, width, fa, la) >= p - 1e-15
    assert single.max() - 1e-12 <= p <= 1 - la + 1e-12
    d = (single - fa) / (1 - fa - la) if fa + la < 1 else np.zeros_like(single)
    np.testing.assert_allclose(p, fa + (1 - fa - la) * (1 - np.prod(1 - d)), rtol=1e-9,
                               atol=1e-12)


def test_every_event_of_the_physics_reaches_the_answer(presses):
    """The events come from the simulated press: C1's switch-on at f1 (about twice C2's whole
    stimulus) is detected on its own, a C1 without the reversal; C2 has none at f1."""
    onset_only = replace(C1, name="onset only", invert_bending_at="never")
    ev = {c.name: events(presses, TrialSpec(condition=c)) for c in (C1, C2, onset_only)}
    # with nothing at f2, the "change at f2" is the drift of the forces with F_N (a few mN)
    assert np.all(ev["C2"][:, 0] == 0) and np.all(ev["onset only"][:, 1] < 0.35 * ev["C2"][:, 1])
    assert np.all(ev["C1"][:, 0] > 1.2 * ev["C2"][:, 1])
    np.testing.assert_allclose(ev["onset only"][:, 0], ev["C1"][:, 0], rtol=1e-12)
    args = (POP.threshold_median_n, POP.width_median, POP.false_alarm_mean, POP.lapse_mean)
    p = {k: p_yes_events(v, *args).mean() for k, v in ev.items()}
    assert p["C2"] < p["onset only"] < p["C1"]
    assert p["onset only"] > POP.false_alarm_mean + 0.2


def test_the_release_left_out_of_the_decision_is_negligible(presses):
    """The model leaves out the release (drive off below 0.2 N; participant.model's
    docstring): on whole simulated presses it is a tenth of the median threshold in C2, and
    adding it as a third event changes the median participant's P(yes) by < 1 % in C1."""
    from psychoclick.device.tactile import TactileModel, _change_at, tactile_traces

    dev = SimulatedDevice()
    dev.reset(seed=0)
    args = (POP.threshold_median_n, POP.width_median, POP.false_alarm_mean, POP.lapse_mean)
    for cond in (C1, C2):
        spec = TrialSpec(condition=cond)
        for press, seed in zip(*presses, strict=True):
            r = dev.run_trial(spec, press, seed=seed)
            _, _, stim = tactile_traces(r.u_m_s, r.force_true_n, spec.drive_frequency_hz,
                                        TactileModel())
            k = int(round(r.events.t_release_s / dev.sample_period_s))
            size, dur, _ = _change_at(stim, k, dev.sample_period_s)
            release = float(effective_stimulus_n(size, dur, POP.integration_time_s))
            two = event_stimuli_n(lambda name, f=r.features: getattr(f, name),
                                  POP.integration_time_s)
            if cond is C2:
                assert release < POP.threshold_median_n / 5, release
            assert p_yes_events(np.r_[two, release], *args) - p_yes_events(two, *args) < 0.01


def test_the_events_are_the_features_of_the_model():
    assert [step for step, _ in EVENTS] == ["onset_step_n", "lateral_step_n"]
    f = replace(ZERO, onset_step_n=0.05, onset_step_duration_s=0.01, lateral_step_n=0.02)
    q = _participant(0.1, 0.05)
    np.testing.assert_allclose(q.events(f), [0.025, 0.02])
    assert q.stimulus(f) == pytest.approx(0.025)


# --- the answer reads the stimulus, never the condition name ---

def _responses(study):
    dev = SimulatedDevice()
    dev.reset(seed=0)
    return simulate_study(study, dev)["response"].tolist()


def test_answers_do_not_read_condition_names():
    study = replace(paper_study(8), participant_ids=("P01", "P02", "P03"))
    base = _responses(study)
    # rename every condition (keys and Condition.name)
    names = {"C0": "nothing", "C1": "reversal", "C2": "bending"}
    renamed = {names[k]: replace(v, condition=replace(v.condition, name=names[k]))
               for k, v in study.conditions.items()}
    st_renamed = replace(study, conditions=renamed,
                         design=replace(study.design, conditions=tuple(names.values())))
    assert _responses(st_renamed) == base
    # swap the names of C1 and C2: same behaviour in the same places, same answers
    swapped = {"C0": study.conditions["C0"],
               "C2": replace(study.conditions["C1"],
                             condition=replace(study.conditions["C1"].condition, name="C2")),
               "C1": replace(study.conditions["C2"],
                             condition=replace(study.conditions["C2"].condition, name="C1"))}
    st_swapped = replace(study, conditions=swapped,
                         design=replace(study.design, conditions=("C0", "C2", "C1")))
    assert _responses(st_swapped) == base


# --- the population file ---

@settings(max_examples=30, deadline=None)
@given(pop=populations, noise=st.floats(0.0, 0.05))
def test_population_yaml_round_trip(tmp_path_factory, pop, noise):
    pop = replace(pop, press=replace(pop.press, sensor_noise_n=noise))
    path = tmp_path_factory.mktemp("pop") / "population.yaml"
    save_population(pop, path, header="a header\nover two lines")
    assert path.read_text().startswith("# a header\n# over two lines\n")
    assert load_population(path) == pop


def test_paper_population_file_loads():
    assert paper_population() == load_population(PAPER_POPULATION_FILE)


@pytest.mark.parametrize("data, match", [
    ({"treshold_median_n": 0.03}, r"'treshold_median_n' \(did you mean 'threshold_median_n'\?\)"),
    ({"lapse_meen": 0.03, "zzz": 1}, r"'lapse_meen' \(did you mean 'lapse_mean'\?\), 'zzz'"),
    ({"press": {"peak_forse_median_n": 1.0}},
     r"unknown press key\(s\) 'peak_forse_median_n' \(did you mean 'peak_force_median_n'\?\)"),
    ({"press": 3}, "'press' must be a mapping"),
    ([1, 2], "must be a mapping"),
    ({"threshold_median_n": -0.1}, "'threshold_median_n' must be > 0"),
    ({"false_alarm_mean": 0.7}, r"'false_alarm_mean' must be in \(0, 0.5\)"),
])
def test_population_errors_name_the_key(tmp_path, data, match):
    path = tmp_path / "pop.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ParameterError, match=match) as exc:
        load_population(path)
    assert str(path) in str(exc.value)
    with pytest.raises(ParameterError, match=match):
        population_from_dict(data)


def test_population_file_errors(tmp_path):
    with pytest.raises(ParameterError, match="cannot read"):
        load_population(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("threshold_median_n: [1, \n")
    with pytest.raises(ParameterError, match="not valid YAML"):
        load_population(bad)


# --- the population file: bounded and finite (issue 13) ---

@pytest.mark.parametrize("data, match", [
    ({"threshold_log_sd": float("nan")}, r"'threshold_log_sd' must be a finite number \(got threshold_log_sd=nan\)"),
    ({"threshold_log_sd": float("inf")}, r"'threshold_log_sd' must be a finite number \(got threshold_log_sd=inf\)"),
    ({"lapse_mean": True}, r"'lapse_mean' must be a number \(got lapse_mean=True\)"),
    ({"width_median": "0.5"}, r"'width_median' must be a number \(got width_median='0.5'\)"),
    ({"threshold_log_sd": 50}, r"'threshold_log_sd' must be in \[0, 3\] \(got threshold_log_sd=50.0\)"),
    ({"lapse_concentration": 1e-9}, r"'lapse_concentration' must be in \[0.1, 10000\]"),
    ({"press": {"peak_force_median_n": float("inf")}},
     r"press: 'peak_force_median_n' must be a finite number \(got peak_force_median_n=inf\)"),
    ({"press": {"hold_within_sigma": 100}}, r"press: 'hold_within_sigma' must be in \[0, 2\]"),
    ({"press": {"hold_median_s": -1}}, r"press: 'hold_median_s' must be >= 0"),
    ({1: 2, "x": 3}, r"unknown population key\(s\) '1', 'x'"),
])
def test_every_population_number_is_finite_and_bounded(data, match):
    with pytest.raises(ParameterError, match=match) as exc:
        population_from_dict(data, source="pop.yaml")
    assert str(exc.value).startswith("pop.yaml: ") and "\n" not in str(exc.value)
    with pytest.raises(ParameterError) as exc:
        population_from_dict(data, source="")
    assert not str(exc.value).startswith(":")


def test_a_binary_population_file_is_one_line(tmp_path):
    bad = tmp_path / "pop.yaml"
    bad.write_bytes(b"\xff\xd8\xff\xe0JFIF\x00")
    with pytest.raises(ParameterError, match="not UTF-8") as exc:
        load_population(bad)
    assert str(bad) in str(exc.value)


def test_the_paper_population_is_within_the_bounds():
    from psychoclick.participant.population import POPULATION_BOUNDS, PRESS_BOUNDS

    pop = paper_population()
    for key, (lo, hi) in POPULATION_BOUNDS.items():
        assert lo <= getattr(pop, key) <= hi, key
    for key, (lo, hi) in PRESS_BOUNDS.items():
        assert lo <= getattr(pop.press, key) <= hi, key


@settings(max_examples=50, deadline=None)
@given(fa=st.floats(0.001, 0.499), la=st.floats(0.001, 0.499), conc=st.floats(0.1, 50.0),
       seed=st.integers(0, 2**32))
def test_every_drawn_participant_guesses_and_lapses_less_than_always(fa, la, conc, seed):
    """Two independent Beta draws can give g + l >= 1 (it failed as g = 0.417, l = 0.603
    for means <= 0.15); the lapse is then drawn truncated to [0, 1 - g), and only then."""
    pop = Population(false_alarm_mean=fa, lapse_mean=la, false_alarm_concentration=conc,
                     lapse_concentration=conc)
    people = pop.draw([f"P{i}" for i in range(40)], np.random.SeedSequence(seed).spawn(40))
    assert all(0 <= q.false_alarm + q.lapse < 1 for q in people)


def test_a_valid_draw_is_unchanged_by_the_truncation():
    from scipy.special import betaincinv, ndtr

    pop = Population(false_alarm_mean=0.15, lapse_mean=0.15)
    z = np.array([[0.0, 0.0, 0.5, -0.3], [0.0, 0.0, 3.0, 4.5]])  # valid, then g + l >= 1
    _, _, g, lapse = pop.parameters_from_normals(z)
    a, b = 0.15 * pop.lapse_concentration, 0.85 * pop.lapse_concentration
    free = betaincinv(a, b, ndtr(z[:, 3]))
    assert lapse[0] == free[0] and g[1] + free[1] >= 1 > g[1] + lapse[1]


def test_a_protocol_of_u_shaped_beta_rates_validates_and_draws_valid_people(tmp_path):
    """Means 0.45 and concentrations 0.1 (U-shaped Betas: g or l near 1 half the time) were
    refused by validate ("cannot be drawn"); every participant now has g + l < 1."""
    from psychoclick.experiment.protocol import load_protocol
    from psychoclick.experiment.study import participants

    f = tmp_path / "u.yaml"
    f.write_text("""name: u
seed: 1
participants:
  count: 40
  population: {false_alarm_mean: 0.45, lapse_mean: 0.45, false_alarm_concentration: 0.1,
               lapse_concentration: 0.1}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
""")
    people = participants(load_protocol(f).study())
    assert len(people) == 40 and all(q.false_alarm + q.lapse < 1 for q in people)
