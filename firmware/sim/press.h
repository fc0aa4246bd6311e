/* The simulated finger's press (psychoclick/device/press_model.py and force.py): a
 * minimum-jerk rise from 0 to the peak, a hold, a minimum-jerk fall, between a 50 ms
 * approach and a 100 ms tail; and the three sensor-noise segments of force.SensorNoise.
 * All in double, in the Python's operation order: the true force and the segment bounds
 * are the host's to the last bit. */
#ifndef PRESS_H
#define PRESS_H

#include <stdint.h>

#define PRESS_APPROACH_S 0.05
#define PRESS_TAIL_S 0.10
/* force.MARGIN_SD: the noise segments' bounds sit 8 noise sd from the thresholds */
#define PRESS_MARGIN_SD 8.0

typedef struct {
    double peak_force_n, press_rate_n_s, hold_s, release_rate_n_s;
} sim_press;

typedef struct {
    double peak, rise, fall, t_hold, t_down;
} press_shape;

void press_shape_init(press_shape *s, const sim_press *p);
/* the true force at time t from the start of the approach, N (force._force_value) */
double press_force(const press_shape *s, double t);
/* force.n_samples: ceil(duration / T), at most UINT32_MAX */
uint32_t press_samples(const sim_press *p);
/* force.segment_bounds: bounds[0] the end of the rise, [1] the start of the low fall, [2] n */
void press_segments(const sim_press *p, double release_n, double noise_n, uint32_t bounds[3]);

#endif
