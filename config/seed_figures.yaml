# The seed's figures, tables and equations with numbers but no scenario, and why they have no
# row in the reproduction report (drive_ros.report.no_scenario_lines renders this list).
# figure: what the seed shows or prints -- why there is no row, and where it is checked instead.
"Tables 5.1, 5.2 (dissertation), Table I (paper)": >-
  runtimes of LP and QP solvers for worst-case problems on a 1.4 GHz CPU: timings of another
  machine and implementation, not a result of the emulation; ours are measured per run
  (summary.json controller_compute_time) and in BENCHMARKS.md, not compared
"Fig. 5.10 (dissertation), Fig. 6 (paper)": >-
  MPC timing on the seed's DSP (up to 100 µs of 125 µs; initialization about 10 µs, LP about
  20 µs at rest): a C implementation on other hardware; our Python step times are reported per
  run (controller_compute_time) and in BENCHMARKS.md, not compared
"Fig. 7 (paper)": >-
  the paper's copy of the dissertation's Fig. 5.11 (speed and torque steps); it prints no
  other number, its rows are those of the fig5_11* scenarios
"Fig. 6.1 at loads other than 10 %": >-
  curves of the controllable losses (6.8) over the flux for several loads; the seed prints
  numbers at 10 % rated torque only (rows of fig6_5a); drive-ros efficiency --out DIR plots all
  loads (test/test_efficiency_figures.py)
"Figs. 6.2, 6.3": >-
  flux trajectories of the steady-state, exact and approximate optimum and the error function
  e(μ, t_s), drawn without printed values; test/test_efficiency_figures.py checks our exact BVP
  against the approximation (max flux error, loss excess, README)
"Fig. 6.9 (c), (d), and its cycle energies": >-
  the cycle's trajectories (speed, torque, flux) drawn without values, and the input energy over
  the duty cycle d drawn as curves; the ranking over d has rows (fig6_9*_d0, d = 0.3, fig6_9*_d0_6),
  but the cycle numbers the text prints (280 J at d = 1, 70 J at d = 0.8) do not fit 41.6
  revolutions in 2.5 s with Θ = 0.044 kg·m² (README), so the seed's d is not recoverable and
  those joules have no row
"Fig. E.3": >-
  zooms of the current step responses of Figs. E.1/E.2 (currents and voltage commands), drawn
  without values
"(F.6), (F.8)": >-
  the steady-state i_d optimum and the torque offset of the end weight are equations, not
  printed numbers: test/test_seed_mpc.py checks the closed loop against them (i_d to 0.01 A;
  the offset settles at the receding-horizon equilibrium, 1.45 × (F.8), README)
