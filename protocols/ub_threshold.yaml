# What the paper could not do: locate the click threshold in U_B by the method of constant
# stimuli. C1 is presented at six bending set-points (U_L stays 0.3 m/s); C0 gives the
# false-alarm rate. The report fits a psychometric function per participant and pooled.
name: ub_threshold
description: Method of constant stimuli over U_B (0.05 to 0.4 m/s, 6 levels) for the C1 click.
seed: 7

participants:
  count: 10
  population: paper

conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}

design:
  repetitions: 10
  order: fullRandom
  max_run: 4
  practice: [C1, C0]
  parametric:
    condition: C1
    parameter: u_b_m_s
    levels: [0.05, 0.1, 0.15, 0.2, 0.3, 0.4]
