# The paper's psychophysical study (EuroHaptics 2020, section 4) run on psychoclick's
# controller instead of the paper's: the same PI plus the feed-forward decoupling of the d/q
# cross-coupling and the finger-load compensation (psychoclick.physics.controller; ours,
# not the paper's). Everything else is protocols/paper.yaml, with its inferred values.
# It uses the same population, calibrated under the paper's controller (the study the
# paper ran): `psychoclick calibrate --check --protocol protocols/paper_psychoclick_controller.yaml`
# checks that this population still predicts Table 1 here (README: predicted Table 1).
name: paper_psychoclick_controller
description: >
  Ten participants press the plate; each of C0, C1, C2 is presented ten times in random
  order after a practice run, and they answer whether they felt a click. The device runs
  psychoclick's controller (decoupled, load-compensated), not the paper's.
seed: 2020

participants:
  count: 10
  population: paper          # the calibration on Table 1 under the paper's controller
  # (protocols/paper.yaml; psychoclick/participant/data/population_paper.yaml), not refitted

stimulus:                    # shared by every condition unless it overrides a field
  f1_n: 0.4                  # both modes on at f1 (C1); paper section 4
  f2_n: 0.7                  # f2 = f1 + 0.3 N: the ellipse reverses (C1), bending on (C2); paper section 4
  release_n: 0.2             # estimate: the paper says only "when the user releases his finger"
  u_b_m_s: 0.3               # inferred from Fig. 11: the study's amplitudes are given only
  u_l_m_s: 0.3               # as "specific vibration speeds" (section 4); Fig. 11 reverses U_Ld = +-U_Bq = 0.3 m/s
  ellipse_phase_deg: 90      # paper section 3.1: U_Ld = U_Bq, U_Lq = U_Bd = 0 (quadrature)

conditions:
  C0: {catch: true}                                                     # nothing
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}      # the click
  C2: {bending_on: f2}                                                  # bending alone at f2

design:
  repetitions: 10            # paper section 4: "all condition are presented 10 times"
  order: random              # "the condition were randomized"; estimate: shuffled within each repetition block
  practice: [C1, C2, C0]     # estimate: the paper's "training period" has no stated length; recorded, not analysed

device:                      # the drive frequency: paper section 3.2, between the two resonances
  drive_frequency_hz: 34200
  fidelity: averaged
  controller:
    response_time_s: 0.002   # paper section 3.1: t_r = 2 ms
    voltage_limit_v: 150     # estimate: Fig. 8's voltage peaks near 100 V fit under it
    decoupling: true         # ours: cancels the d/q cross-coupling (2 ms off resonance)
    load_compensation: true  # ours: feed-forward of the finger's damping from the measured force

reference:
  source: "Paper, Table 1 and section 4 (C1 recognised 95 % of the time)"
  table:
    C2: {median_pct: 30, std_pct: 19.11}
    C1: {median_pct: 100, std_pct: 8.49, mean_pct: 95}
    C0: {median_pct: 100, std_pct: 6.32}
