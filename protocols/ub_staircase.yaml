# The U_B click threshold by two interleaved adaptive procedures per participant: a
# 1-up/2-down staircase (converges on the 70.7 % point, in m/s) and a QUEST (75 %, on
# log10 U_B), with catch trials for the false-alarm rate: a fifth of the trials, at random
# (at least two other trials before each), so that no participant learns when the blank
# press comes. U_L stays 0.3 m/s.
name: ub_staircase
description: Adaptive U_B threshold of the C1 click (staircase + QUEST, interleaved).
seed: 3

participants:
  count: 10
  population: paper

conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}

design:
  practice: [C1, C0]
  catch: {rate: 0.2, min_gap: 2}   # C0, the protocol's catch condition, at random
  adaptive:
    condition: C1
    parameter: u_b_m_s
    interleave: random
    procedures:
      staircase:
        method: staircase
        start: 0.3
        step_sizes: [0.08, 0.04, 0.02, 0.01]
        step_type: lin
        n_up: 1
        n_down: 2
        min_value: 0.005
        max_value: 0.5
        n_reversals: 10
        max_trials: 80
      quest:
        # QUEST's intensity is log10 of U_B (PsychoPy's convention: Watson & Pelli's QUEST
        # assumes a log intensity, and beta 3.5 is a slope per log10 unit): the level
        # presented is 10**x m/s, and the report gives the estimate and its interval in m/s.
        # Every number below except gamma, p_threshold, beta and delta is in log10 units.
        method: quest
        scale: log10
        start_guess: -0.82   # 10**-0.82 = 0.151 m/s
        start_sd: 0.3        # a factor of 2 (10**0.3) either way
        gamma: 0.03
        p_threshold: 0.75
        beta: 3.5            # normal: sd 1/3.5 = 0.29 log10 units; the model's participants
                             # have 0.12-0.27 (median 0.18): shallower, so conservative
        delta: 0.01
        grain: 0.005
        range: 3.0           # grid 10**-2.32 to 10**0.68 m/s
        psychometric: normal
        n_trials: 40
        min_value: -2.301    # 10**-2.301 = 0.005 m/s
        max_value: -0.301    # 10**-0.301 = 0.5 m/s
