# J-3 Test 12 (Fig. 24): controller (21) tracking a sweeping target force
# f_c = 8 + 2 sin(2 pi t / T_c), T_c decreasing after each period (Table 2b), on the sweeping
# end-effector trajectory (T_2 from 10 s to 1 s). The first 60 s (constant f_c) let tau_pred
# adapt (eq. (20), which J-3 advises against under broad-banded targets); it is then held.
/**:
  ros__parameters:
    cosim:
      name: test_12
      description: "Moving end effector and sweeping target force under (21)"
      rig_file: ../rigs/one_dof_rig.yaml
      seed: 12
      trajectory:
        amplitude: 2.0944
        periods: [10.0, 1.0]
        steps: 19
        cycles_per_period: 3
        ramp_time: 10.0
        repeat: true
      target_force:
        mean: 8.0
        amplitude: 2.0
        periods: [10.0, 4.0]
        steps: 7
        cycles_per_period: 1
        start_time: 60.0
        repeat: true
      warmup: 10.0
      settle_time: 20.0
      max_error_limit: 0.2             # N, J-3 V-C: errors remain below about 0.2 N
      runs: [main]
      main:
        phase_controllers: [model_correcting, model_correcting]
        phase_durations: [60.0, 320.0]
        phase_adaptive: [true, false]
        spring_estimator_mode: adapt   # f_c varies: the spring is identifiable (IV-C1)
    winch_controller:
      prediction:
        adaptation_gain: 2.0e-2
