name: fig5_11c_mpc_torque_step_2000rpm
description: >
  MPC torque control (daqp QP), speed imposed at 2000 rpm by the load drive, torque step 0 -> 10 N·m
  at 5 ms, 8 kHz. Voltage circle 280 V: an assumption (the seed does not give the limit of these
  experiments; the paper's 250 V would make 2400 rpm infeasible in steady state with Table B.1).
reproduces: "Fig. 5.11 (c): MPC torque step at 2000 rpm, speed imposed"
seed_reports: "fast, smooth torque change, i_d decoupled from the i_q transient; i_d depends on speed (loss optimum); at 2400 rpm i_d is reduced during the transient (dynamic field weakening)"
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
  analysis.loss_reduction_pct: {value: 2.5, class: "misprint", note: "seed (Fig. 5.11 c text): losses decreased by about 2.5 % by the optimal i_d; its own (5.4) with Table B.1 (k_Fe = 1.27 A/Vs) and (F.6) at this scenario's 10 N·m, 2000 rpm give 1.3 % (ours is its equation)"}
  analysis.rated_copper_loss_W: {value: 47.0, class: misprint, figure: "section 5.3.1 (rated point, Table B.1)", note: "seed: P_Ohm,S = 47 W at rated speed and torque; (5.1) with R = 0.92 Ω and i_q = 6.99 A for 10.5 N·m gives ours (no simulation: ours is its equation)"}
  analysis.rated_hysteresis_loss_W: {value: 200.0, class: calibrated, figure: "section 5.3.1 (rated point, Table B.1)", calibrated: "machine.params.k_fe = 1.27 A/Vs of Table B.1, which the seed identified from this 200 W", note: "(5.2) at the rated point"}
  analysis.mpc_interlay_delta_N2: {value: 0.125, rel_tol: 0.008, class: "closed_form", figure: "Appendix F.3, the Δ(N) table", note: "closed form: Δ(2) = sup ε(s) of (F.23), no emulation; the seed prints 3 decimals (rounded or truncated), so the band is one unit of the last digit (at most 10 %)"}
  analysis.mpc_interlay_delta_N3: {value: 0.064, rel_tol: 0.0156, class: "closed_form", figure: "Appendix F.3, the Δ(N) table", note: "closed form: Δ(3) = sup ε(s) of (F.23), no emulation; the seed prints 3 decimals (rounded or truncated), so the band is one unit of the last digit (at most 10 %)"}
  analysis.mpc_interlay_delta_N4: {value: 0.041, rel_tol: 0.0244, class: "closed_form", figure: "Appendix F.3, the Δ(N) table", note: "closed form: Δ(4) = sup ε(s) of (F.23), no emulation; the seed prints 3 decimals (rounded or truncated), so the band is one unit of the last digit (at most 10 %)"}
  analysis.mpc_interlay_delta_N10: {value: 0.012, rel_tol: 0.0833, class: "closed_form", figure: "Appendix F.3, the Δ(N) table", note: "closed form: Δ(10) = sup ε(s) of (F.23), no emulation; the seed prints 3 decimals (rounded or truncated), so the band is one unit of the last digit (at most 10 %)"}
  analysis.mpc_interlay_delta_N20: {value: 0.005, rel_tol: 0.1, class: "closed_form", figure: "Appendix F.3, the Δ(N) table", note: "closed form: Δ(20) = sup ε(s) of (F.23), no emulation; the seed prints 3 decimals (rounded or truncated), so the band is one unit of the last digit (at most 10 %)"}
