name: fig6_5c_im_rated_torque_step_1_0Nm_iron_loss
variant_of: fig6_5c_im_rated_torque_step_1_0Nm
description: >
  Variant with the iron-loss branch in the plant (machine.im.iron_loss: R_Fe = 1400 Ω of Table B.2, machine.im.params.R_fe, in parallel to the magnetizing branch of the T circuit, the loss model the optimizer's (6.3)/(6.7) assume); the controllers and the optimizer keep their model without the branch. Base:   Efficiency-optimal torque control (chapter 6, Fig. 6.4): torque request 0 -> 1.0 N·m
  at 50 ms at standstill, torque transient (6.23) with λ = 200 1/s (5 ms), flux by the
  rated flux 0.9 Vs (norm operation),
  tracked by the deadbeat flux and current controllers (q = 0.5), i_sd* limited to
  ±7 A, 8 kHz. Start at 0.9 Vs (the rated flux).
  Saturating Table B.2 machine. Energies over the 0.3 s record, a window chosen so that the rated-flux case of Fig. 6.5 (c) gives the seed's 17 J (the seed does not state its
  window; its joules are bench measurements, so compare the ordering).
reproduces: "Fig. 6.5 (c): IM torque step 0 -> 1.0 N·m at 0 rpm, rated flux, with the iron-loss branch"
seed_reports: "energy loss 17 J (dynamic 9 J, steady-state 12 J, rated 17 J)"
seed: 1
T_s: 125.0e-6
duration: 0.3
machine:
  type: im
  im:
    iron_loss: {enabled: true}
  initial: {psi_r: 0.9}
inverter: {limit: hexagon, u_dc: 560.0, hold: ab}
load: {mode: speed, speed_rpm: 0}
controller:
  type: deadbeat
  u_limit: [228.0, 228.0]
  deadbeat: {q: 0.5, T_LP: null}
  im:
    i_sd_limit: [-7.0, 7.0]
    optimizer: {mode: rated, lam: 200.0}
references:
  torque: [[0.0, 0.0], [0.05, 1.0]]
metrics: {signal: torque, energy: true}
seed_values:
  energy.controllable_losses_J: {value: 17, order: "Fig. 6.5: controllable losses, 0 → 1.0 N·m, with the iron-loss branch", class: "calibrated", calibrated: "duration 0.3 s (the energy window; the seed does not state its own), chosen on fig6_5c_im_rated_torque_step_1_0Nm so that rated flux gives the seed's 17 J, and inherited by all six Fig. 6.5/6.6 runs (from the bags the Fig. 6.5 ordering holds only for windows of 0.175 s or more)", note: "seed: bench measurement on the saturating machine; the figure is about this ordering"}
  losses_J: {path: "energy.controllable_losses_J", value: 17, class: "calibrated", calibrated: "duration 0.3 s (the energy window; the seed does not state its own), chosen on fig6_5c_im_rated_torque_step_1_0Nm so that rated flux gives the seed's 17 J, and inherited by all six Fig. 6.5/6.6 runs (from the bags the Fig. 6.5 ordering holds only for windows of 0.175 s or more)", note: "the same window serves all six Fig. 6.5/6.6 runs"}
