#include "plant.h"

#include <math.h>
#include <string.h>

#include "../core/control.h"
#include "../hal/hal.h"
#include "seedtree.h"

#define TWO_PI 6.283185307179586

typedef struct {
    double w0, mass, damping, ffac; /* the true mode: rad/s, kg, N s/m, N/V */
    double dw, rot_r, rot_i, decay0, bgain;
    double f_last, e_r, e_i, g_r, g_i; /* the force-dependent ZOH coefficients */
    double ua_d, ua_q;                 /* the phasor U[k] */
} plant_mode;

static struct {
    wire_plate plate;
    plant_mode m[2];
    sim_finger finger;
    press_shape shape;
    uint32_t n_press;
    uint32_t edges[3]; /* segment ends: rise, high, low fall */
    pcg64 noise[3];
    uint32_t k;    /* the sample the next reading is of */
    double f_true; /* the true force of the last reading */
    uint32_t sensor_fault_at, velocity_fault_at;
} sim;

void sim_init(const wire_plate *plate)
{
    memset(&sim, 0, sizeof sim);
    sim.plate = *plate;
    sim.sensor_fault_at = sim.velocity_fault_at = UINT32_MAX;
}

static double exp_small(double x)
{
    /* kernel._exp_small: e^{-x}, a degree-7 Taylor polynomial for |x| < 0.03 */
    if (-0.03 < x && x < 0.03)
        return 1.0 - x * (1.0 - x / 2.0 * (1.0 - x / 3.0 * (1.0 - x / 4.0 * (
            1.0 - x / 5.0 * (1.0 - x / 6.0 * (1.0 - x / 7.0))))));
    return exp(-x);
}

void sim_plant_reset(const sim_finger *finger, double drive_frequency_hz)
{
    const double period = SAMPLE_PERIOD_S;
    double w_drive = TWO_PI * drive_frequency_hz;
    for (int i = 0; i < 2; i++) {
        const wire_mode *md = &sim.plate.mode[i];
        plant_mode *m = &sim.m[i];
        memset(m, 0, sizeof *m);
        m->w0 = TWO_PI * md->resonance_hz;
        m->mass = md->modal_mass_kg;
        m->damping = md->bandwidth_rad_s * md->modal_mass_kg;
        m->ffac = md->gain_m_s_per_v * m->damping;
        m->dw = w_drive - m->w0;
        m->rot_r = cos(m->dw * period);
        m->rot_i = -sin(m->dw * period);
        m->decay0 = exp(-m->damping / (2.0 * m->mass) * period);
        m->bgain = m->ffac / (2.0 * m->mass);
        m->f_last = -1.0;
    }
    sim.finger = *finger;
}

void sim_arm(const sim_press *press, uint64_t seed, const sim_finger *finger, double release_n,
             double drive_frequency_hz)
{
    sim_plant_reset(finger, drive_frequency_hz);
    press_shape_init(&sim.shape, press);
    sim.n_press = press_samples(press);
    press_segments(press, release_n, SIM_SENSOR_NOISE_N, sim.edges);
    for (unsigned s = 0; s < 3; s++)
        pcg64_child(&sim.noise[s], seed, s);
    sim.k = 0;
    sim.f_true = 0.0;
}

uint32_t sim_press_samples(void) { return sim.n_press; }

float sim_true_force(void) { return (float)sim.f_true; }

void hal_read_velocities(float u_m_s[4])
{
    if (sim.k == sim.velocity_fault_at) {
        for (int i = 0; i < 4; i++)
            u_m_s[i] = (float)NAN;
        return;
    }
    for (int i = 0; i < 2; i++) {
        u_m_s[2 * i] = (float)sim.m[i].ua_d;
        u_m_s[2 * i + 1] = (float)sim.m[i].ua_q;
    }
}

static void coefficients(plant_mode *m, double b)
{
    /* e = e^{lT}, g = (e - 1)/l * N/(2M), l = -alpha - j dw (exact ZOH of eq. 8) */
    const double period = SAMPLE_PERIOD_S;
    double alpha = (m->damping + b) / (2.0 * m->mass);
    double decay = m->decay0 * exp_small(b * period / (2.0 * m->mass));
    m->e_r = decay * m->rot_r;
    m->e_i = decay * m->rot_i;
    double inv_den = 1.0 / (alpha * alpha + m->dw * m->dw);
    double il_r = -alpha * inv_den;
    double il_i = m->dw * inv_den;
    m->g_r = ((m->e_r - 1.0) * il_r - m->e_i * il_i) * m->bgain;
    m->g_i = ((m->e_r - 1.0) * il_i + m->e_i * il_r) * m->bgain;
}

void sim_plant_step(const float v_v[4], double f)
{
    double load = 0.0;
    int have_load = 0;
    for (int i = 0; i < 2; i++) {
        plant_mode *m = &sim.m[i];
        double va_d = (double)v_v[2 * i], va_q = (double)v_v[2 * i + 1];
        /* drive off and plate exactly at rest: the period changes nothing */
        if (va_d == 0.0 && va_q == 0.0 && m->ua_d == 0.0 && m->ua_q == 0.0)
            continue;
        if (f != m->f_last) {
            if (!have_load) {
                /* b = b1 F^a; the square root (the usual exponent) is exact and cheap */
                if (f <= 0.0)
                    load = 0.0;
                else if (sim.finger.exponent == 0.5)
                    load = sqrt(f);
                else
                    load = exp(sim.finger.exponent * log(f));
                have_load = 1;
            }
            m->f_last = f;
            coefficients(m, sim.finger.b1_n_s_m[i] * load);
        }
        double nd = m->e_r * m->ua_d - m->e_i * m->ua_q + m->g_r * va_d - m->g_i * va_q;
        m->ua_q = m->e_r * m->ua_q + m->e_i * m->ua_d + m->g_r * va_q + m->g_i * va_d;
        m->ua_d = nd;
    }
}

void hal_write_voltages(const float v_v[4])
{
    sim_plant_step(v_v, sim.f_true);
    sim.k++;
}

int hal_read_force(float *force_n)
{
    uint32_t k = sim.k;
    double f = press_force(&sim.shape, (double)k * SAMPLE_PERIOD_S);
    unsigned s = k < sim.edges[0] ? 0u : k < sim.edges[1] ? 1u : 2u;
    /* force.sensor_reading: force + noise_n * z, z from the sample's segment, in order */
    double reading = f + SIM_SENSOR_NOISE_N * pcg64_normal(&sim.noise[s]);
    sim.f_true = f;
    *force_n = (float)reading;
    return k == sim.sensor_fault_at; /* a sensor that fails there (tests) */
}

void sim_fail_sensor_at(uint32_t k) { sim.sensor_fault_at = k; }

void sim_fail_velocities_at(uint32_t k) { sim.velocity_fault_at = k; }

void sim_default_press(uint64_t counter, sim_press *press, uint64_t *seed)
{
    /* PressModel's medians and log-sigmas (between participants, within) */
    static const double median[4] = {1.5, 5.0, 0.30, 8.0};
    static const double between[4] = {0.25, 0.30, 0.30, 0.30};
    static const double within[4] = {0.20, 0.20, 0.25, 0.20};
    pcg64 g;
    pcg64_seed(&g, counter, NULL, 0);
    double typical[4], z[4], x[4];
    for (int i = 0; i < 4; i++)
        z[i] = pcg64_normal(&g);
    for (int i = 0; i < 4; i++)
        typical[i] = median[i] * exp(between[i] * z[i]);
    for (int i = 0; i < 4; i++)
        z[i] = pcg64_normal(&g);
    for (int i = 0; i < 4; i++)
        x[i] = typical[i] * exp(within[i] * z[i]);
    press->peak_force_n = x[0];
    press->press_rate_n_s = x[1];
    press->hold_s = x[2];
    press->release_rate_n_s = x[3];
    *seed = pcg64_next(&g) >> 1;
}
