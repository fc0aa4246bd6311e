/* The core and the simulated plate as a shared library for the tests (tests/firmware, through
 * ctypes): the pieces one at a time (CRC, SLIP, the click logic, the seed tree, the press, the
 * PI loops on the plate step by step) and the whole device on a clock the caller sets, with
 * its byte link as two buffers. Also the platform of the fuzz harness (host/fuzz.c). */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "../core/click.h"
#include "../core/control.h"
#include "../core/crc32.h"
#include "../core/device.h"
#include "../core/slip.h"
#include "../hal/hal.h"
#include "../sim/plant.h"
#include "../sim/press.h"
#include "../sim/seedtree.h"

#define EXPORT __attribute__((visibility("default")))

/* ---- the platform: a clock the caller sets, a cycle counter that counts calls ---- */

static uint32_t lib_ms, lib_cycles;

uint32_t hal_millis(void) { return lib_ms; }
uint32_t hal_cycles(void) { return lib_cycles++; }
uint32_t hal_cycles_per_us(void) { return 1000; }
uint32_t hal_tick_stamp(void) { return lib_cycles; }
void hal_link_kick(void) {}
void hal_tick_lock(void) {}
void hal_tick_unlock(void) {}
const char *hal_firmware_id(void) { return "psychoclick-fw/testlib"; }

static const wire_plate PAPER = {{{34100.0, 440.0, 2 * 1.4 / 60, 0.007},
                                  {34250.0, 377.0, 2 * 1.2 / 60, 0.007}}};

static void plate_of(const double p[8], wire_plate *out)
{
    for (int m = 0; m < 2; m++) {
        out->mode[m].resonance_hz = p[4 * m];
        out->mode[m].bandwidth_rad_s = p[4 * m + 1];
        out->mode[m].gain_m_s_per_v = p[4 * m + 2];
        out->mode[m].modal_mass_kg = p[4 * m + 3];
    }
}

static void press_of(const double p[4], sim_press *out)
{
    out->peak_force_n = p[0];
    out->press_rate_n_s = p[1];
    out->hold_s = p[2];
    out->release_rate_n_s = p[3];
}

/* ---- the pieces ---- */

EXPORT uint32_t fw_crc32(const uint8_t *data, size_t n) { return crc32(data, n); }

EXPORT size_t fw_slip_encode(uint8_t *out, const uint8_t *body, size_t n)
{
    return slip_encode(out, body, n);
}

/* Split a byte stream into frames: bodies end to end in out (room for n bytes), their
 * lengths in lens and the slip_result of each in kinds; returns the number of frames. */
EXPORT size_t fw_slip_frames(const uint8_t *in, size_t n, uint8_t *out, size_t *lens,
                             int *kinds, size_t max_frames)
{
    static slip_decoder d;
    slip_reset(&d);
    size_t frames = 0, used = 0;
    for (size_t i = 0; i < n && frames < max_frames; i++) {
        enum slip_result r = slip_feed(&d, in[i]);
        if (r == SLIP_MORE)
            continue;
        size_t len = r == SLIP_FRAME ? d.len : 0;
        memcpy(out + used, d.body, len);
        used += len;
        lens[frames] = len;
        kinds[frames++] = (int)r;
    }
    return frames;
}

EXPORT float fw_threshold_above(double t) { return click_threshold_above(t); }
EXPORT float fw_threshold_below(double t) { return click_threshold_below(t); }

/* The click logic over a force trace: out = k_f1, k_f2, k_release (-1: none), flags. */
EXPORT void fw_click(const float *force, uint32_t n, double f1, double f2, double release,
                     unsigned debounce, int32_t out[4])
{
    click_logic c;
    click_init(&c, f1, f2, release, (uint8_t)debounce);
    for (uint32_t k = 0; k < n; k++)
        click_step(&c, force[k], k);
    out[0] = c.k_f1;
    out[1] = c.k_f2;
    out[2] = c.k_release;
    out[3] = c.k_f1 < 0 ? (SF_NO_F1 | SF_NO_F2)
                        : ((c.k_f2 < 0 ? SF_NO_F2 : 0) | (c.k_release < 0 ? SF_NO_RELEASE : 0));
}

EXPORT uint64_t fw_mulhi64(uint64_t a, uint64_t b) { return mulhi64(a, b); }

/* default_rng(SeedSequence(seed, spawn_key=key)): count raw outputs, doubles and normals,
 * each from a fresh generator */
EXPORT void fw_draws(uint64_t seed, const uint64_t *key, size_t n_key, uint32_t count,
                     uint64_t *raw, double *doubles, double *normals)
{
    pcg64 g;
    pcg64_seed(&g, seed, key, n_key);
    for (uint32_t i = 0; i < count; i++)
        raw[i] = pcg64_next(&g);
    pcg64_seed(&g, seed, key, n_key);
    for (uint32_t i = 0; i < count; i++)
        doubles[i] = pcg64_double(&g);
    pcg64_seed(&g, seed, key, n_key);
    for (uint32_t i = 0; i < count; i++)
        normals[i] = pcg64_normal(&g);
}

EXPORT void fw_force(const double press[4], uint32_t n, double *out)
{
    sim_press p;
    press_shape s;
    press_of(press, &p);
    press_shape_init(&s, &p);
    for (uint32_t k = 0; k < n; k++)
        out[k] = press_force(&s, (double)k * SAMPLE_PERIOD_S);
}

EXPORT uint32_t fw_press_samples(const double press[4])
{
    sim_press p;
    press_of(press, &p);
    return press_samples(&p);
}

EXPORT void fw_segments(const double press[4], double release_n, double noise_n, uint32_t out[3])
{
    sim_press p;
    press_of(press, &p);
    press_segments(&p, release_n, noise_n, out);
}

EXPORT void fw_default_press(uint64_t counter, double press[4], uint64_t *seed)
{
    sim_press p;
    sim_default_press(counter, &p, seed);
    press[0] = p.peak_force_n;
    press[1] = p.press_rate_n_s;
    press[2] = p.hold_s;
    press[3] = p.release_rate_n_s;
}

/* The simulated sensor over a whole press: the readings (float32, what the core sees) and
 * the true force. */
EXPORT void fw_sensor(const double press[4], uint64_t seed, double release_n, uint32_t n,
                      float *reading, float *true_force)
{
    sim_press p;
    press_of(press, &p);
    sim_finger none = {{0, 0}, 0.5};
    sim_init(&PAPER);
    sim_arm(&p, seed, &none, release_n, 34200.0);
    static const float zero[4] = {0, 0, 0, 0};
    for (uint32_t k = 0; k < n; k++) {
        hal_read_force(&reading[k]);
        true_force[k] = sim_true_force();
        hal_write_voltages(zero);
    }
}

EXPORT void fw_tune(const double nominal[8], double drive_hz, double response_time_s,
                    double vmax_v, unsigned flags, float out[8])
{
    wire_plate plate;
    plate_of(nominal, &plate);
    pi_params p;
    const double b1[2] = {0, 0};
    pi_tune(&p, &plate, drive_hz, response_time_s, vmax_v, b1, 0.5, (uint8_t)flags);
    for (int m = 0; m < 2; m++) {
        out[4 * m] = p.g[m].kp;
        out[4 * m + 1] = p.g[m].kit;
        out[4 * m + 2] = p.g[m].dec;
        out[4 * m + 3] = p.g[m].inv_n;
    }
}

EXPORT void fw_open_loop_voltage(const double mode[4], double drive_hz, const double u[2],
                                 double v[2])
{
    wire_mode m = {mode[0], mode[1], mode[2], mode[3]};
    open_loop_voltage(&m, drive_hz, u, v);
}

/* The four PI loops (the core, float32) on the plate (the simulation, double), step by step
 * as psychoclick/physics/kernel.py runs one trial: cmd (n, 4) set-points (voltages open
 * loop), enable (n, 2), force_true (n) the finger's load on the plate, force_ctrl (n) the
 * reading the load compensation uses; u_out, v_out (n, 4) the measured velocities and the
 * applied voltages of each period. finger / finger_ctrl: b1 bending, b1 longitudinal, a. */
EXPORT void fw_loop(const double plate_true[8], const double plate_nominal[8],
                    const double finger[3], const double finger_ctrl[3], double drive_hz,
                    double response_time_s, double vmax_v, unsigned flags, uint32_t n,
                    const double *cmd, const uint8_t *enable, const double *force_true,
                    const float *force_ctrl, float *u_out, float *v_out)
{
    wire_plate truth, nominal;
    plate_of(plate_true, &truth);
    plate_of(plate_nominal, &nominal);
    sim_init(&truth);
    sim_finger f = {{finger[0], finger[1]}, finger[2]};
    sim_plant_reset(&f, drive_hz);
    pi_params p;
    pi_tune(&p, &nominal, drive_hz, response_time_s, vmax_v, finger_ctrl, finger_ctrl[2],
            (uint8_t)flags);
    pi_state s[2];
    memset(s, 0, sizeof s);
    for (uint32_t k = 0; k < n; k++) {
        float u[4], v[4];
        hal_read_velocities(u);
        float load = (p.flags & CF_LOAD_COMPENSATION) ? pi_load(&p, force_ctrl[k]) : 0.0f;
        for (int m = 0; m < 2; m++) {
            const float c[2] = {(float)cmd[4 * k + 2 * m], (float)cmd[4 * k + 2 * m + 1]};
            pi_step(&p, m, &s[m], enable[2 * k + m], c, u + 2 * m, load, v + 2 * m);
        }
        memcpy(u_out + 4 * k, u, sizeof u);
        memcpy(v_out + 4 * k, v, sizeof v);
        sim_plant_step(v, force_true[k]);
    }
}

/* ---- the device on a clock the caller sets ---- */

EXPORT void fw_dev_init(unsigned capabilities)
{
    lib_ms = 0;
    lib_cycles = 0;
    device_init(&PAPER, capabilities);
    sim_fail_sensor_at(UINT32_MAX);
    sim_fail_velocities_at(UINT32_MAX);
}

EXPORT void fw_dev_set_ms(uint32_t ms) { lib_ms = ms; }
EXPORT size_t fw_dev_rx(const uint8_t *data, size_t n) { return device_rx_push(data, n); }

EXPORT uint32_t fw_dev_tx(uint8_t *out, uint32_t cap)
{
    uint32_t got = 0;
    while (got < cap) {
        uint32_t n;
        const uint8_t *p = device_tx_peek(&n);
        if (n == 0)
            break;
        if (n > cap - got)
            n = cap - got;
        memcpy(out + got, p, n);
        device_tx_consume(n);
        got += n;
    }
    return got;
}

EXPORT void fw_dev_poll(void) { device_poll(); }
EXPORT void fw_dev_tick(void) { device_tick(); }
EXPORT int fw_dev_tick_ready(void) { return device_tick_ready(); }
EXPORT int fw_dev_streaming(void) { return device_streaming(); }
EXPORT void fw_dev_sensor_fault_at(uint32_t k) { sim_fail_sensor_at(k); }
EXPORT void fw_dev_velocity_fault_at(uint32_t k) { sim_fail_velocities_at(k); }
EXPORT void fw_dev_tick_lost(void) { device_tick_lost(); }
EXPORT void fw_dev_link_reset(void) { device_link_reset(); }
