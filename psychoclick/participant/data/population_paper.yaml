# psychoclick calibrate --replicates 200 --seed 0
# simulated study: paper (controller 'paper')
# fitted to the paper Table 1; loss 1.8 -> 0.22
threshold_median_n: 0.03288814471667226
threshold_log_sd: 0.24428015685818033
width_median: 0.4910291876089326
width_log_sd: 0.2
false_alarm_mean: 0.036708977524114325
false_alarm_concentration: 8.0
lapse_mean: 0.026084284094310035
lapse_concentration: 8.0
integration_time_s: 0.01
press:
  peak_force_median_n: 1.5
  peak_force_between_sigma: 0.25
  peak_force_within_sigma: 0.2
  press_rate_median_n_s: 5.0
  press_rate_between_sigma: 0.3
  press_rate_within_sigma: 0.2
  hold_median_s: 0.3
  hold_between_sigma: 0.3
  hold_within_sigma: 0.25
  release_rate_median_n_s: 8.0
  release_rate_between_sigma: 0.3
  release_rate_within_sigma: 0.2
  sensor_noise_n: 0.005
