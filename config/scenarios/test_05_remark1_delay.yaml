# Like J-3 Test 5 (Fig. 16) and Remark 1: fast trajectory, f_c = 8 N, controller (7); the
# control cycle delay is raised artificially by one sample (5 ms) every 10th period. Remark 1
# predicts an increase of the force error amplitude of tau_add * a_theta_dot * k_theta_r
# (0.056 N for 5 ms at 1.36 rad/s in J-3).
/**:
  ros__parameters:
    cosim:
      name: test_05
      description: "Remark 1: +5 ms position feedforward delay every 10 periods under (7)"
      rig_file: ../rigs/one_dof_rig.yaml
      seed: 5
      trajectory:
        amplitude: 2.0944
        periods: [4.0]
        ramp_time: 8.0
      target_force: {mean: 8.0, amplitude: 0.0}
      added_delay_times: [0.0, 40.0, 80.0]
      added_delay_values: [0.0, 0.005, 0.010]
      warmup: 10.0
      settle_time: 8.0
      runs: [main]
      main:
        phase_controllers: [feedforward]
        phase_durations: [120.0]
        spring_estimator_mode: offline
