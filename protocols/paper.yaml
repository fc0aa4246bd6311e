# The paper's psychophysical study (EuroHaptics 2020, section 4), as published.
name: paper
description: >
  Ten participants press the plate; each of C0, C1, C2 is presented ten times in random
  order after a practice run, and they answer whether they felt a click.
seed: 2020

participants:
  count: 10
  population: paper          # the calibration on Table 1 (psychoclick/participant/data/population_paper.yaml)

stimulus:                    # shared by every condition unless it overrides a field
  f1_n: 0.4                  # both modes on at f1 (C1)
  f2_n: 0.7                  # f2 = f1 + 0.3 N: the ellipse reverses (C1), bending on (C2)
  release_n: 0.2             # drive off when the force falls below this
  u_b_m_s: 0.3               # set-points, paper Fig. 11
  u_l_m_s: 0.3
  ellipse_phase_deg: 90

conditions:
  C0: {catch: true}                                                     # nothing
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}      # the click
  C2: {bending_on: f2}                                                  # bending alone at f2

design:
  repetitions: 10
  order: random              # shuffled within each repetition block
  practice: [C1, C2, C0]     # the training period: recorded, not analysed

device:
  drive_frequency_hz: 34200
  fidelity: averaged
  controller:
    response_time_s: 0.002
    voltage_limit_v: 150
    decoupling: true
    load_compensation: true

reference:
  source: "Paper, Table 1 and section 4 (C1 recognised 95 % of the time)"
  table:
    C2: {median_pct: 30, std_pct: 19.11}
    C1: {median_pct: 100, std_pct: 8.49, mean_pct: 95}
    C0: {median_pct: 100, std_pct: 6.32}
