# J-3 Test 9 (Table 1, Fig. 22): fast end-effector trajectory (Table 2: T_2 = 4 s,
# Delta_theta_c2 = 2 pi / 3), f_c = 8 N, controller switched (7) -> (17) -> (21).
/**:
  ros__parameters:
    cosim:
      name: test_09
      description: "J-3 Test 9: fast trajectory, f_c = 8 N, controllers (7) -> (17) -> (21)"
      rig_file: ../rigs/one_dof_rig.yaml
      seed: 9
      trajectory:
        amplitude: 2.0944
        periods: [4.0]
        ramp_time: 8.0
      target_force: {mean: 8.0, amplitude: 0.0}
      warmup: 10.0
      settle_time: 20.0
      runs: [main]
      main:
        phase_controllers: [feedforward, predictive, model_correcting]
        phase_durations: [120.0, 120.0, 120.0]
        phase_adaptive: [false, true, true]
        spring_estimator_mode: offline     # f_c is constant: the spring is not identifiable
        model_estimator_mode: adapt
    winch_controller:
      prediction:
        adaptation_gain: 2.0e-2            # k_tau of J-3 Test 8
