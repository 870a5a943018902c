name: fig4_3b_conv_L_1_7_fast_est_meas_filter
variant_of: fig4_3b_conv_L_1_7_fast_est
description: >
  Variant with an analog first-order anti-aliasing filter T_f = 23 µs per phase in front of the current A/D converter (sensor.filter_time_constant; the seed names no filter, Appendix B only a current transducer and two A/D converters). T_f is calibrated on Fig. 2.8 (a): it is the value that gives the PI's 40.4 % overshoot there (23 µs ≈ T_s/2.7, corner 6.9 kHz near the Nyquist frequency 8 kHz). Not fitted to this figure. The deadbeat analysis has no filter, so its stability-limit row is left out here. Base: Conventional deadbeat (q = 1, feedback linearization (3.31)) with fast estimator T_LP = 3 T_s, L̂ = 1.7L (both axes). i_q step 0 -> 1 A at 2 ms, zero speed (the seed gives no step height; 1 A keeps the first deadbeat voltage, 115 V nominal and 196 V at L̂ = 1.7L, inside U_q = 215.6 V, i.e. in the linear range). Error decay over two 1 ms windows from two periods after the step.
reproduces: "Fig. 4.3 (b): conventional deadbeat, L̂ = 1.7L, T_LP = 3 T_s, 0 rpm, with measurement filter"
seed_reports: 'the stability limit at L̂ = 1.7L with a fast disturbance estimator: too high control voltage, the too strong counteraction repeats, an undamped oscillation'
seed: 1
T_s: 6.25e-05
duration: 0.02
inverter: {limit: circle, u_max: 220.0, hold: ab}
sensor: {filter_time_constant: 2.3e-05}
load: {mode: speed, speed_rpm: 0}
controller:
  type: deadbeat
  deadbeat: {q: 1.0, T_LP: null}
  scale: {L_d: 1.7, L_q: 1.7}
references:
  i_q:
  - [0.0, 0.0]
  - [0.002, 1.0]
metrics: {signal: i_q, oscillation: true, window: 0.001, analysis: true}
seed_values:
  oscillation.decay: {value: 1.0, class: prediction, note: 'seed: undamped oscillation at its stated stability limit 1.7 L (decay = late / early error peak, 1 = undamped); the analysis puts the limit at 1.75 L, so at 1.7 L the oscillation decays slowly'}
