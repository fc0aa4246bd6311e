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
  f2_minus_f1_n: 0.3         # f2 = f1 + this gap, in (0, 100] N: the click's moment, which moves with f1 (the paper's gap: f1 0.4 N, f2 0.7 N; validate warns below it). f2_n: 0.7 instead would fix f2 whatever f1 is
  release_n: 0.2             # release threshold, in [0, 100] N, below f1: the drive stops when the force falls below it
  u_b_m_s: 0.3               # bending-mode set-point amplitude U_B, in [0, 10] m/s (paper Fig. 11)
  u_l_m_s: 0.3               # longitudinal-mode set-point amplitude U_L, in [0, 10] m/s
  ellipse_phase_deg: 90      # phase of U_B ahead of U_L, in [-360, 360] deg: 90 puts the modes in quadrature (the elliptical motion)

response: yes_no             # what the participant answers after each press: yes_no (felt a click? y / n), or 2ifc (two presses per trial, the condition in one, the catch condition C0 in the other: which held the click? 1 / 2); add confidence: 1-4 as {task: yes_no, confidence: 1-4} for a rating after each answer

instructions:                # what the participant reads before the practice, before the main trials and at the end (a key continues); leave a text out for psychoclick's own
  practice: >                # shown before the practice trials
    Press the plate with your fingertip and release it. Then say whether you felt
    a click (y for yes, n for no). First, a few practice trials.
  main: >                    # shown before the main trials
    The practice is over. Now the experiment: answer as before.
  end: >                     # shown at the end; only the experimenter's key (Ctrl-E) passes it
    Thank you! You have finished. Please tell the experimenter.
breaks:                      # a break screen (a key continues) for the participant
  every: 30                  # after every this many main trials, in [1, 10000] (between_blocks: true adds one between blocks)

conditions:                  # name -> when each mode switches on (f1, f2 or never); catch: true means the correct answer is no
  C0: {catch: true}                                                     # nothing: a catch trial
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}      # the click: U_B reverses at f2
  C2: {bending_on: f2}                                                  # bending alone from f2

design:
  repetitions: 10            # presentations of each condition, in [1, 1000]
  order: random              # random (shuffled within each repetition block), fullRandom (all trials shuffled) or sequential
  practice: [C1, C2, C0]     # the training trials, in this order, before the first block: recorded, not analysed (at most 100)
  # more design tools (README, Protocols): blocks: {A: [C1, C0], B: [C2, C0]} runs conditions in blocks; counterbalance: latin-square orders the
  # blocks (or the conditions, each its own block) across participants by a Williams design; catch: {rate: 0.2, min_gap: 2} places catch
  # trials at random; repeat_invalid: true presents again a trial whose press never reached f1

device:
  drive_frequency_hz: 34200  # drive frequency, in (0, 1e+06] Hz: 34.2 kHz in the paper, between the modes' resonances (34.1, 34.25 kHz)
  fidelity: averaged         # averaged (the (d,q) phasor model, paper eq. 8: fast) or carrier (every ultrasonic cycle: slow)
  backend: simulated         # who runs the presses: simulated (the model of the paper's plate on this computer) or serial (the real device, at url)
  url: null                  # backend serial: the device's URL, serial:///dev/ttyACM0?baudrate=115200 or socket://HOST:PORT (psychoclick emulate); psychoclick run --device URL overrides both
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
