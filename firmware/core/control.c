#include "control.h"

#include <math.h>

#define TWO_PI 6.283185307179586

void pi_tune(pi_params *p, const wire_plate *nominal, double drive_frequency_hz,
             double response_time_s, double voltage_limit_v, const double comp_b1[2],
             double comp_exp, uint8_t flags)
{
    const double t = SAMPLE_PERIOD_S;
    double w_drive = TWO_PI * drive_frequency_hz;
    for (int m = 0; m < 2; m++) {
        const wire_mode *md = &nominal->mode[m];
        double tau = 2.0 / md->bandwidth_rad_s;
        double g = md->gain_m_s_per_v;
        /* controller.tune_mode, in its operation order */
        double a = exp(-t / tau);
        double pole = pow(0.05, t / response_time_s);
        double kp = (1 - pole) / ((1 - a) * g);
        double ki_t = kp * (1 - a);
        double w0 = TWO_PI * md->resonance_hz;
        double damping = md->bandwidth_rad_s * md->modal_mass_kg;
        double force_factor = g * damping;
        p->g[m].kp = (float)kp;
        p->g[m].kit = (float)ki_t;
        p->g[m].dec = (float)(tau * (w_drive - w0) / g);
        p->g[m].inv_n = (float)(1.0 / force_factor);
        p->comp_b1[m] = (float)comp_b1[m];
    }
    p->comp_exp = (float)comp_exp;
    p->vmax = (float)voltage_limit_v;
    p->vmax2 = p->vmax * p->vmax;
    if (flags & CF_OPEN_LOOP)
        flags &= (uint8_t)~(CF_DECOUPLING | CF_LOAD_COMPENSATION | CF_ANTI_WINDUP);
    p->flags = flags;
}

float pi_load(const pi_params *p, float force_n)
{
    if (!(force_n > 0.0f))
        return 0.0f;
    if (p->comp_exp == 0.5f)
        return sqrtf(force_n);
    return expf(p->comp_exp * logf(force_n));
}

void pi_step(const pi_params *p, int m, pi_state *s, int enable, const float cmd[2],
             const float u[2], float load, float va[2])
{
    const pi_gains *g = &p->g[m];
    float v_d, v_q;
    if (!enable) {
        v_d = v_q = 0.0f;
        s->i_d = s->i_q = 0.0f;
    } else if (p->flags & CF_OPEN_LOOP) {
        v_d = cmd[0];
        v_q = cmd[1];
        float mag2 = v_d * v_d + v_q * v_q;
        if (mag2 > p->vmax2) {
            float sc = p->vmax / sqrtf(mag2);
            v_d *= sc;
            v_q *= sc;
        }
    } else {
        float e_d = cmd[0] - u[0];
        float e_q = cmd[1] - u[1];
        float ff_d = 0.0f, ff_q = 0.0f;
        if (p->flags & CF_DECOUPLING) {
            /* j c U = (-c U_q, c U_d) */
            ff_d -= g->dec * u[1];
            ff_q += g->dec * u[0];
        }
        if (p->flags & CF_LOAD_COMPENSATION) {
            float cb = p->comp_b1[m] * load * g->inv_n;
            ff_d += cb * u[0];
            ff_q += cb * u[1];
        }
        /* V[k] = K_P e[k] + I[k], then I[k+1] = I[k] + K_I T e[k] (controller docstring) */
        v_d = g->kp * e_d + s->i_d + ff_d;
        v_q = g->kp * e_q + s->i_q + ff_q;
        float n_d = s->i_d + g->kit * e_d;
        float n_q = s->i_q + g->kit * e_q;
        float mag2 = v_d * v_d + v_q * v_q;
        if (mag2 > p->vmax2) {
            float sc = p->vmax / sqrtf(mag2);
            v_d *= sc;
            v_q *= sc;
            if (p->flags & CF_ANTI_WINDUP) {
                /* conditional integration: frozen while saturated, kept within the limit */
                n_d = s->i_d;
                n_q = s->i_q;
                float im2 = n_d * n_d + n_q * n_q;
                if (im2 > p->vmax2) {
                    float si = p->vmax / sqrtf(im2);
                    n_d *= si;
                    n_q *= si;
                }
            }
        }
        s->i_d = n_d;
        s->i_q = n_q;
    }
    if (p->flags & CF_COMPUTATION_DELAY) {
        va[0] = s->vp_d;
        va[1] = s->vp_q;
        s->vp_d = v_d;
        s->vp_q = v_q;
    } else {
        va[0] = v_d;
        va[1] = v_q;
    }
}

void open_loop_voltage(const wire_mode *mode, double drive_frequency_hz, const double u[2],
                       double v[2])
{
    /* SimulatedDevice._open_loop_voltages: per_volt = G / (1 + j tau dw), V = U / per_volt,
     * per_volt by CPython's complex division, V by numpy's */
    double tau = 2.0 / mode->bandwidth_rad_s;
    double dw = TWO_PI * (drive_frequency_hz - mode->resonance_hz);
    double g = mode->gain_m_s_per_v;
    /* per_volt = g / (1 + j c), c = tau dw */
    double c = tau * dw, pr, pi;
    if (fabs(1.0) >= fabs(c)) {
        double ratio = c / 1.0, den = 1.0 + c * ratio;
        pr = (g + 0.0 * ratio) / den;
        pi = (0.0 - g * ratio) / den;
    } else {
        double ratio = 1.0 / c, den = 1.0 * ratio + c;
        pr = (g * ratio + 0.0) / den;
        pi = (0.0 * ratio - g) / den;
    }
    /* V = (u0 + j u1) / (pr + j pi), numpy's complex division (scaled by 1/den) */
    if (fabs(pr) >= fabs(pi)) {
        double ratio = pi / pr, scl = 1.0 / (pr + pi * ratio);
        v[0] = (u[0] + u[1] * ratio) * scl;
        v[1] = (u[1] - u[0] * ratio) * scl;
    } else {
        double ratio = pr / pi, scl = 1.0 / (pi + pr * ratio);
        v[0] = (u[0] * ratio + u[1]) * scl;
        v[1] = (u[1] * ratio - u[0]) * scl;
    }
}
