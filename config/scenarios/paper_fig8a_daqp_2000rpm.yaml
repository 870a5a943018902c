name: paper_fig8a_daqp_2000rpm
description: >
  QP vs LP comparison of the EPE paper's Fig. 8: MPC torque step 0 -> 10 N·m at 5 ms with speed
  imposed at 2000 rpm, solver daqp, voltage circle 280 V (assumption, see fig5_11*).
reproduces: "EPE paper Fig. 8 (a): torque step at 2000 rpm, solver daqp"
seed_reports: "(a) 2000 rpm: no real difference between QP and LP; (b) 2400 rpm: with QP the dynamic field weakening is much more intense and of longer duration"
seed: 1
T_s: 125.0e-6
duration: 0.015
inverter: {limit: circle, u_max: 280.0, hold: ab}
load: {mode: speed, speed_rpm: 2000}
controller: {type: mpc, mpc: {solver: daqp}}
references:
  torque: [[0.0, 0.0], [0.005, 10.0]]
metrics: {signal: torque, analysis: true}
seed_values:
  analysis.loss_reduction_pct: {value: 4.0, class: "misprint", figure: "EPE paper, section V (2000 rpm)", note: "paper: losses decreased by about 4 % at 2000 rpm (the dissertation says 2.5 %); (5.4) with Table B.1 and (F.6) give 1.3 % (ours is its equation)"}
  analysis.rated_copper_loss_W: {value: 43.0, class: misprint, figure: "EPE paper, section III (rated operation)", note: "paper: about 43 W copper loss in rated operation (the dissertation says 47 W); (5.1) with Table B.1 gives ours"}
