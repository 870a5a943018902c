name: pi_backemf
description: >
  Your own controller against the bench: the plug-in examples/pi_backemf.py (dq PI, internal-model
  tuning alpha_c = 2 pi 400 rad/s, back-EMF and cross-coupling feed-forward) controls the PMSM of
  Table B.1 at a constant 1000 rpm (back-EMF n_p w psi_PM = 105 V); torque step 0 -> 5 N·m at 5 ms.
reproduces: "example plug-in (docs/controller_plugins.md): PI with back-EMF feed-forward at 1000 rpm"
seed: 1
T_s: 62.5e-6
duration: 0.015
inverter: {limit: circle, u_max: 220.0, hold: ab}
load: {mode: speed, speed_rpm: 1000}
controller:
  type: custom
  custom:
    class: examples/pi_backemf.py:PIBackEMF   # relative to the working directory
    params: {alpha_c: 2513.3, feedforward: true}
references:
  torque: [[0.0, 0.0], [0.005, 5.0]]
metrics: {signal: i_q}
