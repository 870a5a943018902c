name: fig2_8b_pi_L_double_meas_filter
variant_of: fig2_8b_pi_L_double
description: >
  Variant with an analog first-order anti-aliasing filter T_f = 23 µs per phase in front of the current A/D converter (sensor.filter_time_constant; the seed names no filter, Appendix B only a current transducer and two A/D converters). T_f is calibrated on Fig. 2.8 (a): it is the value that gives the PI's 40.4 % overshoot there (23 µs ≈ T_s/2.7, corner 6.9 kHz near the Nyquist frequency 8 kHz). The limit row is the consequence of the Fig. 2.8 (a) calibration on the same loop (analysis.pi_stability_limit with the filter; the seed's own (2.37) column is without it). Base: PI symmetric optimum with the controller assuming twice the inductance (L̂ = 2L, Δ = 1), zero speed, i_q step 0 -> 2 A at 2 ms. Stability limit (analysis summary) of the derived loop with the exact plant 3.52 L, of the printed (2.37) 3.50 L (the seed states Δ = 1.7, L̂ = 2.7 L).
reproduces: "Fig. 2.8 (b): PI, symmetric optimum, L̂ = 2L, 0 rpm, with measurement filter"
seed_reports: a badly damped oscillation and a much stronger overshoot; stability limit stated at Δ = 1.7 (L̂ = 2.7 L)
seed: 1
T_s: 6.25e-05
duration: 0.008
inverter: {limit: circle, u_max: 220.0, hold: ab}
sensor: {filter_time_constant: 2.3e-05}
load: {mode: speed, speed_rpm: 0}
controller:
  type: pi
  scale: {L_d: 2.0, L_q: 2.0}
references:
  i_q:
  - [0.0, 0.0]
  - [0.002, 2.0]
metrics: {signal: i_q, analysis: true}
seed_values:
  analysis.pi_stability_limit: {value: 2.7, class: misprint, model: analysis.pi_stability_limit_2_37, note: 'seed: stability limit at Δ = 1.7, i.e. L̂ = 2.7 L; its printed (2.37) gives 3.50 (exactly 7/2 for R = 0), the derived loop with the exact plant 3.52 (the bench agrees, test_seed_pi)'}
