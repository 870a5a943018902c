name: fig4_12a_conv_ping_0_25A
variant_of: fig4_12a_conv_ping
description: >
  Sensitivity run: the assumed ping amplitude moved to ±0.25 A on phases b/c (0.29 A on β = q; the seed gives no amplitude, the base assumes ±0.5 A). Base:
  Conventional deadbeat (q = 1, feedback linearization (3.31)) with fast estimator T_LP = 3 T_s and a periodic electromagnetic ping on the current measurement lines: +0.5 A on phase b and -0.5 A on phase c in one sample every 2 ms from 5 ms (0.58 A on β = q at standstill; the seed gives no amplitude, so only the ratio of the reactions of (a) and (b) is comparable, the linear loop makes it independent of the amplitude). Zero speed, i_q step 0 -> 1 A at 2 ms, pings in steady state. Reaction: the largest |Δu_q| of the command within 1 ms after the ping, relative to U_q = 215.6 V.
reproduces: "Fig. 4.12 (a): measurement noise (ping), conventional deadbeat q = 1"
seed_reports: "the deadbeat controller reacts with about 40 % of the available voltage to the ping (a), the mixed approach only with about 15 % and does not influence the real current signal that much (b): the noise is amplified less in the feedback loop (q < 1)"
seed: 1
T_s: 62.5e-6
duration: 0.02
inverter: {limit: circle, u_max: 220.0, hold: ab}
sensor: {ping: [0.0, 0.25, -0.25], ping_period: 0.002, ping_start: 0.005}
load: {mode: speed, speed_rpm: 0}
controller:
  type: deadbeat
  deadbeat: {q: 1.0, T_LP: null}
references:
  i_q: [[0.0, 0.0], [0.002, 1.0]]
metrics: {signal: i_q, ping: true, window: 0.001}
