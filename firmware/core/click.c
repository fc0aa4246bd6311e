#include "click.h"

#include <math.h>

float click_threshold_above(double t)
{
    float f = (float)t;
    /* the largest float <= t: then x > f <=> x > t for every float x */
    if ((double)f > t)
        f = nextafterf(f, -INFINITY);
    return f;
}

float click_threshold_below(double t)
{
    float f = (float)t;
    if ((double)f < t)
        f = nextafterf(f, INFINITY);
    return f;
}

void click_init(click_logic *c, double f1_n, double f2_n, double release_n, uint8_t debounce)
{
    c->f1 = click_threshold_above(f1_n);
    c->f2 = click_threshold_above(f2_n);
    c->release = click_threshold_below(release_n);
    c->debounce = debounce ? debounce : 1;
    c->state = CLICK_IDLE;
    c->run_f1 = c->run_f2 = c->run_release = 0;
    c->k_f1 = c->k_f2 = c->k_release = -1;
}

static uint8_t count(uint8_t run, int past)
{
    return past ? (uint8_t)(run < 255 ? run + 1 : 255) : 0;
}

unsigned click_step(click_logic *c, float x, uint32_t k)
{
    unsigned fired = 0;
    switch (c->state) {
    case CLICK_IDLE:
        c->run_f1 = count(c->run_f1, x > c->f1);
        if (c->run_f1 < c->debounce)
            break;
        c->k_f1 = (int32_t)k;
        c->state = CLICK_ON;
        fired |= FIRED_F1;
        /* f2 counts from the f1 sample on, the release from the next one */
        c->run_f2 = count(0, x > c->f2);
        c->run_release = 0;
        if (c->run_f2 >= c->debounce) {
            c->k_f2 = (int32_t)k;
            c->state = CLICK_AFTER_F2;
            fired |= FIRED_F2;
        }
        break;
    case CLICK_ON:
        c->run_f2 = count(c->run_f2, x > c->f2);
        c->run_release = count(c->run_release, x < c->release);
        if (c->run_f2 >= c->debounce) {
            c->k_f2 = (int32_t)k;
            c->state = CLICK_AFTER_F2;
            c->run_release = 0; /* the release is searched after f2 */
            fired |= FIRED_F2;
        } else if (c->run_release >= c->debounce) {
            c->k_release = (int32_t)k; /* released before f2: no f2 */
            c->state = CLICK_RELEASED;
            fired |= FIRED_RELEASE;
        }
        break;
    case CLICK_AFTER_F2:
        c->run_release = count(c->run_release, x < c->release);
        if (c->run_release >= c->debounce) {
            c->k_release = (int32_t)k;
            c->state = CLICK_RELEASED;
            fired |= FIRED_RELEASE;
        }
        break;
    default:
        break;
    }
    return fired;
}
