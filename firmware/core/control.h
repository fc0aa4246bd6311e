/* The four (d,q) PI loops, as psychoclick/physics/controller.py defines them and
 * psychoclick/physics/kernel.py runs them (averaged path), in float32 on the Cortex-M4F's FPU.
 *
 * Tuning (once per CONFIGURE, in double): per mode, on the plate the controller believes in,
 * tau = 2/(D/M), a = exp(-T/tau), p = 0.05^(T/t_r), K_P = (1 - p)/((1 - a) G), K_I T =
 * K_P (1 - a): the PI zero on the plant pole, a first-order loop that settles in t_r.
 *
 * Per period k and mode (V[k] from U[k]):
 *   e = U_ref - U; V = K_P e + I + V_ff; I' = I + K_I T e
 *   V_ff = j (2 M dw / N) U (decoupling) + b_hat(F) U / N (load compensation)
 *   |V| > V_max: V scaled to V_max; with anti-windup I' = I, itself kept within V_max
 *   computation delay: V[k] is applied one period late
 *   open loop: V = the command (the voltages the stored plate needs), limited to V_max
 *   drive off: V = 0 and I = 0 */
#ifndef CONTROL_H
#define CONTROL_H

#include <stdint.h>

#include "wire.h"

#define SAMPLE_PERIOD_S 1e-4

typedef struct {
    float kp;    /* V s/m */
    float kit;   /* K_I T, V s/m */
    float dec;   /* 2 M dw / N = tau dw / G, V s/m */
    float inv_n; /* 1 / N, V/N */
} pi_gains;

typedef struct {
    pi_gains g[2];
    float comp_b1[2]; /* the controller's finger model, N s/m at 1 N */
    float comp_exp;
    float vmax, vmax2;
    uint8_t flags; /* CF_* of CONFIGURE */
} pi_params;

typedef struct {
    float i_d, i_q;   /* integrator */
    float vp_d, vp_q; /* the voltage computed last period (computation delay) */
} pi_state;

/* Gains for both modes from the nominal plate; open loop disables decoupling, load
 * compensation and anti-windup (they need the loop). */
void pi_tune(pi_params *p, const wire_plate *nominal, double drive_frequency_hz,
             double response_time_s, double voltage_limit_v, const double comp_b1[2],
             double comp_exp, uint8_t flags);
/* F^a of the controller's finger model (0 for F <= 0): sqrtf for the usual a = 0.5 */
float pi_load(const pi_params *p, float force_n);
/* One period of mode m: writes the voltage applied this period into va. */
void pi_step(const pi_params *p, int m, pi_state *s, int enable, const float cmd[2],
             const float u[2], float load, float va[2]);

/* The open-loop drive: the (d,q) voltage the nominal mode needs for a set-point,
 * V = U (1 + j tau dw) / G (eq. 13 inverted), in double as the host computes it. */
void open_loop_voltage(const wire_mode *mode, double drive_frequency_hz, const double u[2],
                       double v[2]);

#endif
