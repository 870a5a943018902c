name: fig2_8a_pi_nominal_carrier_pwm
variant_of: fig2_8a_pi_nominal
description: >
  Variant with the inverter's switching within each period: regular-sampled symmetric carrier PWM with min/max zero sequence (= SVPWM), T_sw = 2 T_s = 125 µs (8 kHz, double update: the current sampled at every carrier peak and valley; the seed bench's ratio, section 5.1.2: 8 kHz sampling, 4 kHz switching), u_dc = 560 V (Appendix B: 325 V = u_dc/sqrt(3) with SVM; as the dead-time variants), the plant integrated exactly through the switching intervals: inverter.modulation carrier. Base: PI symmetric optimum at nominal inductance, zero speed, i_q step 0 -> 2 A at 2 ms.
reproduces: "Fig. 2.8 (a): PI, symmetric optimum, nominal parameters, 0 rpm, with carrier PWM"
seed_reports: "characteristic overshoot 40.4 % (measured); the discrete loop (2.37) gives about 31 %"
seed: 1
T_s: 62.5e-6
duration: 0.008
inverter: {limit: circle, u_max: 220.0, hold: ab, u_dc: 560.0, modulation: carrier, switching_period: 125.0e-6}
load: {mode: speed, speed_rpm: 0}
controller: {type: pi}
references:
  i_q: [[0.0, 0.0], [0.002, 2.0]]
metrics: {signal: i_q, analysis: true}
seed_values:
  step.overshoot: {value: 40.4, class: "prediction", model: "analysis.pi_overshoot_euler_pct", note: "prediction (the bench run against the seed's bench measurement; it fails): the seed's 40.4 % is measured on its bench, not computed from (2.37), so it is no misprint; its own loop (2.36)/(2.37) (Euler plant, as printed) gives 31 % (shown beside ours), our bench (exact plant) 31.1 %"}
