#include "press.h"

#include <math.h>

#include "../core/control.h"

void press_shape_init(press_shape *s, const sim_press *p)
{
    /* a minimum-jerk ramp of height P and duration D has peak slope 15 P / (8 D) */
    s->peak = p->peak_force_n;
    s->rise = 15 * p->peak_force_n / (8 * p->press_rate_n_s);
    s->fall = 15 * p->peak_force_n / (8 * p->release_rate_n_s);
    s->t_hold = PRESS_APPROACH_S + s->rise;
    s->t_down = s->t_hold + p->hold_s;
}

double press_force(const press_shape *s, double t)
{
    double f;
    if (t < PRESS_APPROACH_S) {
        f = 0.0;
    } else if (t < s->t_hold) {
        double x = (t - PRESS_APPROACH_S) / s->rise;
        f = x * x * x * (10.0 - 15.0 * x + 6.0 * x * x);
    } else if (t < s->t_down) {
        f = 1.0;
    } else {
        double x = (t - s->t_down) / s->fall;
        if (x > 1.0)
            x = 1.0;
        f = 1.0 - x * x * x * (10.0 - 15.0 * x + 6.0 * x * x);
    }
    return s->peak * f;
}

static uint32_t ceil_samples(double t)
{
    double n = ceil(t / SAMPLE_PERIOD_S);
    if (!(n >= 0.0))
        return 0;
    return n >= 4294967295.0 ? UINT32_MAX : (uint32_t)n;
}

uint32_t press_samples(const sim_press *p)
{
    double rise = 15 * p->peak_force_n / (8 * p->press_rate_n_s);
    double fall = 15 * p->peak_force_n / (8 * p->release_rate_n_s);
    return ceil_samples(PRESS_APPROACH_S + rise + p->hold_s + fall + PRESS_TAIL_S);
}

static double invert_min_jerk(double y)
{
    /* force._invert_min_jerk: bisection, with pow as the Python's mid**3 */
    double lo = 0.0, hi = 1.0;
    for (int i = 0; i < 60; i++) {
        double mid = 0.5 * (lo + hi);
        if (pow(mid, 3.0) * (10 - 15 * mid + 6 * mid * mid) < y)
            lo = mid;
        else
            hi = mid;
    }
    return lo;
}

void press_segments(const sim_press *p, double release_n, double noise_n, uint32_t bounds[3])
{
    press_shape s;
    press_shape_init(&s, p);
    uint32_t n = press_samples(p);
    uint32_t k_rise = ceil_samples(PRESS_APPROACH_S + s.rise);
    if (k_rise > n)
        k_rise = n;
    double level = (release_n + PRESS_MARGIN_SD * noise_n) / p->peak_force_n;
    double t_low = level >= 1.0 ? s.t_down : s.t_down + invert_min_jerk(1.0 - level) * s.fall;
    double fl = floor(t_low / SAMPLE_PERIOD_S);
    uint32_t k_low = !(fl >= 0.0) ? 0 : fl >= 4294967295.0 ? UINT32_MAX : (uint32_t)fl;
    if (k_low < k_rise)
        k_low = k_rise;
    if (k_low > n)
        k_low = n;
    bounds[0] = k_rise;
    bounds[1] = k_low;
    bounds[2] = n;
}
