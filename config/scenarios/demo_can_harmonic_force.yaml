# make demo-can: J-3 configuration 1 (Fig. 9b, the end effector fixed to the roof suspension
# point, the drum does not move) tracking the harmonic target force f_c = 9 + 7 sin(2 pi t / 10)
# (Table 2b) for 60 s with controller (7) and the online spring estimate (J-3 Tests 1-2).
# config/graphs/demo_can.yaml plays it through the CANopen bridge and an emulated CiA 402
# drive; reathm-cosim runs the same scenario in-process on the simulated rig:
#   reathm-cosim config/scenarios/demo_can_harmonic_force.yaml --out demo_can.json
/**:
  ros__parameters:
    cosim:
      name: demo_can
      description: "Configuration 1, harmonic f_c = 9 + 7 sin(2 pi t / 10), controller (7) with adaptive spring"
      rig_file: ../rigs/one_dof_rig.yaml
      seed: 1
      trajectory: {amplitude: 0.0}
      target_force: {mean: 9.0, amplitude: 7.0, periods: [10.0], cycles_per_period: 6}
      warmup: 5.0
      settle_time: 5.0
      runs: [main]
      main:
        phase_controllers: [feedforward]
        phase_durations: [60.0]
        spring_estimator_mode: adapt    # f_c varies: the spring is identifiable (IV-C1)
    one_dof_rig:
      configuration: 1
