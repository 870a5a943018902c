name: fig2_8a_pi_nominal_meas_filter
variant_of: fig2_8a_pi_nominal
description: >
  Variant with an analog first-order anti-aliasing filter T_f = 23 µs per phase in front of the current A/D converter (sensor.filter_time_constant; the seed names no filter, Appendix B only a current transducer and two A/D converters). T_f is calibrated on Fig. 2.8 (a): it is the value that gives the PI's 40.4 % overshoot there (23 µs ≈ T_s/2.7, corner 6.9 kHz near the Nyquist frequency 8 kHz). This variant's overshoot row is therefore the calibration, not a prediction. Base: PI symmetric optimum at nominal inductance, zero speed, i_q step 0 -> 2 A at 2 ms.
reproduces: "Fig. 2.8 (a): PI, symmetric optimum, nominal parameters, 0 rpm, with measurement filter"
seed_reports: characteristic overshoot 40.4 % (measured); the discrete loop (2.37) gives about 31 %
seed: 1
T_s: 6.25e-05
duration: 0.008
inverter: {limit: circle, u_max: 220.0, hold: ab}
sensor: {filter_time_constant: 2.3e-05}
load: {mode: speed, speed_rpm: 0}
controller: {type: pi}
references:
  i_q:
  - [0.0, 0.0]
  - [0.002, 2.0]
metrics: {signal: i_q, analysis: true}
seed_values:
  step.overshoot: {value: 40.4, class: calibrated, calibrated: 'sensor.filter_time_constant = 23 µs, chosen to meet this 40.4 % (the analysis pi_closed_loop(T_f) gives 40.25 % on the measured current, the bench''s plant current 40.48 %)', note: 'a bench measurement of the seed; base: 31 % without a filter'}
