# A study of the click on the ultrasonic button, designed as the paper's (EuroHaptics 2020,
# section 4): C0, C1 and C2 presented ten times each in random order after a practice run;
# the participant answers whether they felt a click. Written by `psychoclick init`.
# Edit what your study changes, then: psychoclick validate THIS_FILE; psychoclick run THIS_FILE
# (add --participant human for a person at the terminal). Fields left out take the
# defaults of docs/protocol.md; every value here is checked by `psychoclick validate`.

name: NAME                   # the study's name: 1 to 32 letters, digits, '_' or '-', starting with a letter or digit (names the session directories)
description: >               # free text: what the study is
  Ten participants press the plate; each of C0, C1, C2 is presented ten times in random
  order after a practice run, and they answer whether they felt a click.
seed: 2020                   # integer in [0, 2^63 - 1]: the same seed gives the same trial order, presses and model answers

participants:
  count: 10                  # how many, in [1, 1000], named P01, P02, ...; or give `ids: [S1, S2, ...]` instead
  population: paper          # the simulated participants: 'paper' (calibrated on the paper's Table 1), a population file, or an inline mapping

stimulus:                    # shared by every condition unless the condition sets the field itself
  f1_n: 0.4                  # switch-on threshold f1, in (0, 100] N: the ultrasound starts when the press force reaches it
  f2_n: 0.7                  # inversion threshold f2, in (0, 100] N, above f1 (default f1 + 0.3 N): the click's moment
  release_n: 0.2             # release threshold, in [0, 100] N, below f1: the drive stops when the force falls below it
  u_b_m_s: 0.3               # bending-mode set-point amplitude U_B, in [0, 10] m/s (paper Fig. 11)
  u_l_m_s: 0.3               # longitudinal-mode set-point amplitude U_L, in [0, 10] m/s
  ellipse_phase_deg: 90      # phase of U_B ahead of U_L, in [-360, 360] deg: 90 puts the modes in quadrature (the elliptical motion)

conditions:                  # name -> when each mode switches on (f1, f2 or never); catch: true means the correct answer is no
  C0: {catch: true}                                                     # nothing: a catch trial
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}      # the click: U_B reverses at f2
  C2: {bending_on: f2}                                                  # bending alone from f2

design:
  repetitions: 10            # presentations of each condition, in [1, 1000]
  order: random              # random (shuffled within each repetition block), fullRandom (all trials shuffled) or sequential
  practice: [C1, C2, C0]     # the training trials, in this order, before the first block: recorded, not analysed (at most 100)

device:
  drive_frequency_hz: 34200  # drive frequency, in (0, 1e+06] Hz: 34.2 kHz in the paper, between the modes' resonances (34.1, 34.25 kHz)
  fidelity: averaged         # averaged (the (d,q) phasor model, paper eq. 8: fast) or carrier (every ultrasonic cycle: slow)
  controller:                # the paper's PI control of each mode, as published (paper section 3)
    response_time_s: 0.002   # closed-loop response time, in [0.0002, 1] s (at least two 100 us DSP periods)
    voltage_limit_v: 150     # amplifier voltage limit, in (0, 1000] V
    decoupling: false        # the paper's PI has no decoupling of the d/q components (true adds it)
    load_compensation: false # nor a compensation of the finger's load (true adds it)

reference:                   # optional: a table to compare this study's Table 1 with (success rates in %, in [0, 100])
  source: "Paper, Table 1 and section 4 (C1 recognised 95 % of the time)"
  table:
    C2: {median_pct: 30, std_pct: 19.11}
    C1: {median_pct: 100, std_pct: 8.49, mean_pct: 95}
    C0: {median_pct: 100, std_pct: 6.32}
