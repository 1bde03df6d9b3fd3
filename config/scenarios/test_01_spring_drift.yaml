# Like J-3 Test 1 (Table 1, Fig. 12): online estimation of the clockspring characteristics with
# controller (7), configuration 1 (fixed end effector), harmonic target force
# f_c = 9 + 7 sin(2 pi t / 10) (Table 2b). The spring alters after 300 s (here: k_theta_r -10 %
# and theta_0 +0.1 rad over 30 s). Run "adaptive" estimates online (IV-C1), run "offline" keeps
# the rig values, for comparison.
/**:
  ros__parameters:
    cosim:
      name: test_01
      description: "Spring drift with fixed end effector: online k_theta_r, theta_0 vs offline values"
      rig_file: ../rigs/one_dof_rig.yaml
      seed: 1
      trajectory: {amplitude: 0.0}
      target_force:
        mean: 9.0
        amplitude: 7.0
        periods: [10.0]
      warmup: 60.0                     # the first window of K samples is still filling
      settle_time: 0.0
      runs: [adaptive, offline]
      adaptive:
        phase_controllers: [feedforward]
        phase_durations: [600.0]
        spring_estimator_mode: adapt
      offline:
        phase_controllers: [feedforward]
        phase_durations: [600.0]
        spring_estimator_mode: offline
    one_dof_rig:
      configuration: 1
      drift: {start: 300.0, end: 330.0, stiffness_change: -0.8, offset_change: 0.1}
