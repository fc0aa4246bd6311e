# The U_B click threshold by two interleaved adaptive procedures per participant: a
# 1-up/2-down staircase (converges on the 70.7 % point) and a QUEST (75 %), with catch
# trials for the false-alarm rate: a fifth of the trials, at random (at least two other
# trials before each), so that no participant learns when the blank press comes. U_L stays
# 0.3 m/s.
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
        method: quest
        start_guess: 0.15
        start_sd: 0.1
        gamma: 0.03
        p_threshold: 0.75
        beta: 3.5
        delta: 0.01
        grain: 0.002
        range: 0.5
        psychometric: normal
        n_trials: 40
        min_value: 0.005
        max_value: 0.5
