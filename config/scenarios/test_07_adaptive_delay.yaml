# J-3 Test 7 (Fig. 20): the adaptive delay prediction procedure (IV-A2, eq. (20)) with the
# predictive feedforward controller (17), fast trajectory, f_c = 8 N. tau_pred starts at 0 and
# the procedure starts after 50 s with k_tau = 2e-3.
/**:
  ros__parameters:
    cosim:
      name: test_07
      description: "Adaptive tau_pred under (17), started after 50 s, k_tau = 2e-3"
      rig_file: ../rigs/one_dof_rig.yaml
      seed: 7
      trajectory:
        amplitude: 2.0944
        periods: [4.0]
        ramp_time: 8.0
      target_force: {mean: 8.0, amplitude: 0.0}
      warmup: 10.0
      settle_time: 10.0
      runs: [main]
      main:
        phase_controllers: [predictive, predictive]
        phase_durations: [50.0, 450.0]
        phase_adaptive: [false, true]
        spring_estimator_mode: offline
    winch_controller:
      prediction:
        horizon: 0.0
        adaptation_gain: 2.0e-3
        adaptation_removes_model: true   # correct c_s,r sgn first (J-3 IV-A2, last paragraphs)
