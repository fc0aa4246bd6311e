/* The click logic of docs/wire-protocol.md section 4 (psychoclick/device/click.py), one force
 * reading at a time: debounced thresholds, the one-way order idle -> f1 -> f2 -> release.
 *
 * A threshold is crossed at the debounce-th consecutive reading past it (> f1, > f2,
 * < release). f1 counts from sample 0; f2 from the f1 sample itself (a reading at f1 that is
 * already past f2 counts); the release from the sample after f1 (or after f2 once f2 has
 * fired). f2 is lost if the release comes first; no f1, no f2 and no release.
 *
 * The thresholds arrive as f64 and the readings are f32: each is rounded toward the side
 * that makes the float32 comparison exact (f1 and f2 down, the release up), so that for
 * every float32 reading x, x > f1_f32 is the same as x > f1 in double precision, and the
 * events are those click.detect_events finds on the same float32 readings. */
#ifndef CLICK_H
#define CLICK_H

#include <stdint.h>

enum click_state { CLICK_IDLE = 0, CLICK_ON = 1, CLICK_AFTER_F2 = 2, CLICK_RELEASED = 3 };
/* events fired by one reading, as bits */
enum click_fired { FIRED_F1 = 1, FIRED_F2 = 2, FIRED_RELEASE = 4 };

typedef struct {
    float f1, f2, release;
    uint8_t debounce;
    uint8_t state;
    uint8_t run_f1, run_f2, run_release;
    int32_t k_f1, k_f2, k_release; /* -1 until fired */
} click_logic;

/* x > t exactly as x > t_f64, for float32 x */
float click_threshold_above(double t);
/* x < t exactly as x < t_f64 */
float click_threshold_below(double t);

void click_init(click_logic *c, double f1_n, double f2_n, double release_n, uint8_t debounce);
/* the reading of sample k; returns the FIRED_* bits of the events it fired */
unsigned click_step(click_logic *c, float force_n, uint32_t k);

#endif
