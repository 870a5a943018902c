name: fig6_9b_flywheel_steady_state_friction_0_0043
variant_of: fig6_9b_flywheel_steady_state
description: >
  Sensitivity run: the fitted bearing friction moved to 0.0043 N·m·s/rad (about 140 J per cycle; the seed's "about 120 J" read as 100-140 J, the base fits 0.0037). Base:
  Fixed-distance fixed-time positioning (seed Fig. 6.9): 41.6 revolutions in 2.5 s from 0.1 s,
  trapezoidal speed reference with duty cycle d = 0.3 (share of the cycle at constant speed;
  our reading of the seed's d, drive_ros.core.profiles.positioning_points; d = 0 peaks at
  2000 rpm), flywheel Θ = 0.044 kg·m² (rotor inertia neglected), bearing friction
  0.0037 N·m·s/rad (about the seed's 120 J per cycle). Speed PI every 8 periods,
  symmetric optimum K_p = Θ/(2 T_σ), T_i = 4 T_σ on the whole lag between τ* and the speed:
  T_σ = 1 ms (speed sampling) + 0.5 ms (current loop) + 1/λ = 5 ms (the optimizer's torque
  transient (6.23)), i.e. K_p = 3.385 N·m·s/rad, T_i = 26 ms (without the 5 ms the loop
  limit-cycles at 40 Hz between the ±12 N·m limits); torque limit 12 N·m; both current axes limited to ±7 A as on the seed's bench (i_sd by the flux controller, i_sq after the torque conversion (2.27)); steady-state flux
  (start at the 0.2 Vs lower limit), deadbeat flux and
  current control q = 0.5, 8 kHz, saturating Table B.2 machine. Sweep d with
  `drive-ros sweep fig6_9b_flywheel_steady_state --grid references.positioning.d=0,0.3,0.6`.
reproduces: "Fig. 6.9 (b): flywheel positioning cycle, input energy with steady-state flux"
seed_reports: "input energy: dynamic <= steady-state < rated flux over the swept d; about 120 J output (bearing friction)"
seed: 1
T_s: 125.0e-6
duration: 2.7
machine:
  type: im
  initial: {psi_r: 0.2}
inverter: {limit: hexagon, u_dc: 560.0, hold: ab}
load: {mode: inertia, J: 0.044, friction: 0.0043}
controller:
  type: deadbeat
  u_limit: [228.0, 228.0]
  deadbeat: {q: 0.5, T_LP: null}
  im:
    i_sd_limit: [-7.0, 7.0]
    i_sq_limit: 7.0
    optimizer: {mode: steady_state, lam: 200.0}
references:
  positioning: {revolutions: 41.6, time: 2.5, t0: 0.1, d: 0.3}
speed_control: {enabled: true, decimation: 8, K_p: 3.3846153846153846, T_i: 0.026, tau_max: 12.0}
metrics: {signal: speed, energy: true, cruise: true, window: 0.1}
