name: fig4_12a_conv_ping_meas_filter
variant_of: fig4_12a_conv_ping
description: >
  Variant with an analog first-order anti-aliasing filter T_f = 23 µs per phase in front of the current A/D converter (sensor.filter_time_constant; the seed names no filter, Appendix B only a current transducer and two A/D converters). T_f is calibrated on Fig. 2.8 (a): it is the value that gives the PI's 40.4 % overshoot there (23 µs ≈ T_s/2.7, corner 6.9 kHz near the Nyquist frequency 8 kHz). The ping is added at the A/D input, after the filter (its width is unknown; a ping through the 23 µs filter would leak only a = e^(-T_s/T_f) = 0.066 of itself into the next sample either way). Base: Conventional deadbeat (q = 1, feedback linearization (3.31)) with fast estimator T_LP = 3 T_s and a periodic electromagnetic ping on the current measurement lines: +0.5 A on phase b and -0.5 A on phase c in one sample every 2 ms from 5 ms (0.58 A on β = q at standstill; the seed gives no amplitude, so only the ratio of the reactions of (a) and (b) is comparable, the linear loop makes it independent of the amplitude). Zero speed, i_q step 0 -> 1 A at 2 ms, pings in steady state. Reaction: the largest |Δu_q| of the command within 1 ms after the ping, relative to U_q = 215.6 V.
reproduces: "Fig. 4.12 (a): measurement noise (ping), conventional deadbeat q = 1, with measurement filter"
seed_reports: 'the deadbeat controller reacts with about 40 % of the available voltage to the ping (a), the mixed approach only with about 15 % and does not influence the real current signal that much (b): the noise is amplified less in the feedback loop (q < 1)'
seed: 1
T_s: 6.25e-05
duration: 0.02
inverter: {limit: circle, u_max: 220.0, hold: ab}
sensor:
  ping: [0.0, 0.5, -0.5]
  ping_period: 0.002
  ping_start: 0.005
  filter_time_constant: 2.3e-05
load: {mode: speed, speed_rpm: 0}
controller:
  type: deadbeat
  deadbeat: {q: 1.0, T_LP: null}
references:
  i_q:
  - [0.0, 0.0]
  - [0.002, 1.0]
metrics: {signal: i_q, ping: true, window: 0.001}
seed_values:
  ping.u_q_reaction_fraction: {value: 0.4, class: calibrated, calibrated: 'sensor.ping: 0.5 A on phases b/c, assumed (the seed gives no amplitude) and the reaction scales with it; only the ratio (b)/(a) is a prediction (fig4_12b)', note: about 40 % of the available voltage}
