/* The simulated plate behind the HAL's analog front-end: the averaged two-mode plate of
 * paper eq. 8 (psychoclick/physics/kernel.py, "averaged"), the finger's load on it
 * (physics/finger.py) and the 10 kHz force sensor with its noise stream
 * (device/force.py, seedtree.py). In double precision: the plant is the reference the
 * float32 core is compared against, not firmware (it replaces the plate, the amplifiers
 * and the converters). Its velocities and force reach the core as float32, as from a
 * converter.
 *
 * Per period k: hal_read_force() gives the sensor reading of sample k (the press's true
 * force at t = kT plus the noise of its segment), hal_read_velocities() U[k], and
 * hal_write_voltages(V[k]) integrates the plate over [kT, (k+1)T] exactly (ZOH through
 * the exponential) with the finger's damping at the true force of sample k. */
#ifndef PLANT_H
#define PLANT_H

#include <stdint.h>

#include "../core/wire.h"
#include "press.h"

/* PressModel.sensor_noise_n: 5 mN rms */
#define SIM_SENSOR_NOISE_N 0.005

typedef struct {
    double b1_n_s_m[2]; /* bending, longitudinal damping at 1 N */
    double exponent;    /* b = b1 (F / 1 N)^a */
} sim_finger;

/* the true plate (the stored plate: the emulator drives the plate it stores) */
void sim_init(const wire_plate *plate);
/* A trial from rest: the press, the noise seed, the finger, the release threshold (it
 * places the noise segments) and the drive frequency. */
void sim_arm(const sim_press *press, uint64_t seed, const sim_finger *finger, double release_n,
             double drive_frequency_hz);
/* The plate alone, for the tests' step-by-step comparisons: from rest, then one period
 * under the voltages v with the finger at the true force f (N). */
void sim_plant_reset(const sim_finger *finger, double drive_frequency_hz);
void sim_plant_step(const float v_v[4], double force_true_n);
/* the sensor fails (hal_read_force returns nonzero) at sample k of the trials to come
 * (UINT32_MAX: never; for the tests of ERROR sensor) */
void sim_fail_sensor_at(uint32_t k);
/* the velocity readings are NaN at sample k of the trials to come (ERROR internal) */
void sim_fail_velocities_at(uint32_t k);
/* the samples of the armed press (force.n_samples) */
uint32_t sim_press_samples(void);
/* the true force of the sample last read, N */
float sim_true_force(void);
/* PressModel().press(participant_typical(rng), rng) and then rng.integers(2**63) with
 * rng = default_rng(counter): the press (and noise seed) the simulated finger makes when
 * the host sends no SIM_TRIAL */
void sim_default_press(uint64_t counter, sim_press *press, uint64_t *seed);

#endif
