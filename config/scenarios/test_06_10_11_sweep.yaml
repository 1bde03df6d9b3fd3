# J-3 Tests 6, 10 and 11 (Table 1, Fig. 23): MAE* as a function of the period T_2 of the
# sweeping end-effector trajectory (Table 2: T_2 from 10 s to 1 s, every 10th period, over 75
# steps, Delta_theta_c2 = 2 pi / 3), f_c = 8 N, one run per controller (7), (17), (21).
/**:
  ros__parameters:
    cosim:
      name: tests_06_10_11
      description: "Sweeping trajectory 10 s -> 1 s, f_c = 8 N, controllers (7), (17), (21)"
      rig_file: ../rigs/one_dof_rig.yaml
      seed: 6
      trajectory:
        amplitude: 2.0944
        periods: [10.0, 1.0]
        steps: 75
        spacing: linear
        cycles_per_period: 10
        ramp_time: 10.0
      target_force: {mean: 8.0, amplitude: 0.0}
      warmup: 30.0
      settle_time: 30.0
      runs: [test_06, test_10, test_11]
      test_06:
        phase_controllers: [feedforward]
        spring_estimator_mode: offline
      test_10:
        phase_controllers: [predictive]
        spring_estimator_mode: offline
      test_11:
        phase_controllers: [model_correcting]
        spring_estimator_mode: offline
    winch_controller:
      prediction:
        adaptive: true
        adaptation_gain: 2.0e-2
