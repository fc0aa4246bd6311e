# A threshold by an adaptive staircase: each trial's level of one trial parameter (here the
# bending set-point U_B of the click C1) follows the participant's previous answers. A
# 1-up/2-down staircase converges on the level felt 70.7 % of the time; catch trials (C0)
# placed at random give the false-alarm rate. Written by `psychoclick init`.
# Edit what your study changes, then: psychoclick validate THIS_FILE; psychoclick run THIS_FILE
# (add --participant human for a person at the terminal). Fields left out take their
# defaults (the paper's); every value here is checked by `psychoclick validate`.

name: NAME                   # the study's name: 1 to 32 letters, digits, '_' or '-', starting with a letter or digit (names the session directories)
description: Adaptive U_B threshold of the C1 click (1-up/2-down staircase).   # free text: what the study is
seed: 3                      # integer in [0, 2^63 - 1]: the same seed gives the same presses, catch trials and model answers

participants:
  count: 10                  # how many, in [1, 1000], named P01, P02, ...; or give `ids: [S1, S2, ...]` instead
  population: paper          # the simulated participants: 'paper' (calibrated on the paper's Table 1), a population file, or an inline mapping

stimulus:                    # shared by every condition; the adapted parameter's value comes from the staircase
  f1_n: 0.4                  # switch-on threshold f1, in (0, 100] N: the ultrasound starts when the press force reaches it
  f2_minus_f1_n: 0.3         # f2 = f1 + this gap, in (0, 100] N: the click's moment, which moves with f1 (the paper's gap: f1 0.4 N, f2 0.7 N; validate warns below it). f2_n: 0.7 instead would fix f2 whatever f1 is
  release_n: 0.2             # release threshold, in [0, 100] N, below f1: the drive stops when the force falls below it
  u_l_m_s: 0.3               # longitudinal-mode set-point amplitude U_L, in [0, 10] m/s, the same on every trial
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

design:
  practice: [C1, C0]         # the training trials before the staircase: recorded, not analysed (at most 100)
  catch:                     # catch trials (the protocol's catch condition, C0) placed at random, never periodically
    rate: 0.2                # their share of the trials, in (0, 1), below 1 / (min_gap + 1)
    min_gap: 2               # at least this many other trials before each catch trial
  repeat_invalid: true       # a press that never reached f1 is recorded as invalid and its level presented again (at most 2 times)
  adaptive:
    condition: C1            # the condition whose level adapts
    parameter: u_b_m_s       # the trial parameter adapted: one of u_b_m_s, u_l_m_s, u_m_s (both set-points), f2_minus_f1_n, ellipse_phase_deg, drive_frequency_hz, f1_n, inversion_delay_s
    interleave: random       # with several procedures: random or sequential choice of the next one
    procedures:              # name -> settings; add a `method: quest` procedure to run one interleaved
                             # (with `scale: log10`, its settings in log10 units: protocols/ub_staircase.yaml)
      staircase:
        method: staircase
        start: 0.3           # first level, in the parameter's unit (u_b_m_s: m/s, in [0, 10])
        step_sizes: [0.08, 0.04, 0.02, 0.01]   # the step, then the next one after each reversal (the last is kept)
        step_type: lin       # lin (add/subtract the step), log or db (multiply/divide; every level > 0)
        n_up: 1              # consecutive "no" answers before the level goes up (a stronger stimulus)
        n_down: 2            # consecutive "yes" answers before it goes down: 1-up/2-down converges on 70.7 %
        min_value: 0.005     # the level is kept in [min_value, max_value], the parameter's unit
        max_value: 0.5
        n_reversals: 10      # stop after this many reversals ...
        max_trials: 80       # ... or this many trials at most

device:                      # the paper's plate, drive and controller unless set here (the paper template lists them)
  backend: simulated         # who runs the presses: simulated (the model of the paper's plate on this computer) or serial (the real device, at url)
  url: null                  # backend serial: the device's URL, serial:///dev/ttyACM0?baudrate=115200 or socket://HOST:PORT (psychoclick emulate); psychoclick run --device URL overrides both
