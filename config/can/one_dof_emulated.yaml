# CANopen bridge of the J-3 1-DOF rig in configuration 1 (Fig. 9b: the end effector of
# actuator 1 is fixed, the drum does not move): the CiA 402 drive of winch_1 in cyclic
# synchronous position mode, here EMULATED in the bridge's process on python-can's virtual bus
# (reathm_sim's emulated_canopen_bridge node, can.emulate_drives). Load after
# config/rigs/one_dof_rig.yaml (safe pretension, force bounds, nominal k_theta_r and theta_0).
# Keys: reathm_winch_driver/canopen_bridge/config.py; emulation keys:
# reathm_sim/emulated_drives.py. On the rig: reathm_winch_driver's canopen_bridge node,
# interface socketcan, channel can0, no emulate_drives, and the vendor's EDS and objects
# (config/can/winch_drives.yaml).
/**:
  ros__parameters:
    can:
      interface: virtual
      channel: reathm_one_dof_can
      emulate_drives: true
      init_on_start: true
      sync_period: 0.005            # s, 200 Hz: SYNC + RPDO target position every cycle
      heartbeat_period: 0.1
      heartbeat_timeout: 0.35
      master_node_id: 127
      master_heartbeat_period: 0.1
      drive_heartbeat_timeout: 0.35
      transition_timeout: 0.5
      # s, older TPDO feedback is a latched fault. 0.1 s on the rig (config/can/winch_drives.yaml);
      # here the drive and the bridge share one Python process on a possibly busy computer, and
      # a stall of that process would look like a dead drive.
      feedback_timeout: 0.25
      command_timeout: 0.1
      sdo_timeout: 0.3
      safe_ramp_speed: 5.0
      max_speed: 20.0               # rad/s, fastest shaft or drum: a target moves at most
                                    # max_speed x sync_period per cycle; feedback faster is a
                                    # fault
      drum_velocity_window: 5       # samples of the drum encoder behind d theta_w / dt
      winches: [winch_1]
      winch_1:
        node_id: 1
        eds: package://reathm_winch_driver/eds/winch_drive.eds
        position_scale: 5.992112452678286e-06   # rad/count: 2 pi / 2^20 (motor encoder)
        drum_angle: {index: 0x2100, subindex: 0, scale: 0.00038349519697141029, offset: 0.0}
        force: {index: 0x2110, subindex: 0, scale: 0.001, offset: 0.0}   # N/count
      # What stands behind the emulated drive: the true actuator 1 of config/rigs/one_dof_rig.yaml
      # (one_dof_rig.actuator_1: tau_cs, k_theta_r 2 % stiffer and theta_0 0.02 rad off the
      # nominal values the controller starts from) and its load cell (eq. 2.8).
      emulation:
        seed: 1
        servo_delay: 0.015            # s, tau_cs
        spring_stiffness_scale: 1.02  # true k_theta_r = 8.16 N/rad
        spring_offset_error: 0.02     # rad
        drum_angle: 0.0               # rad, the fixed drum
        load_cell: {scale_error: 0.0, bias: 0.05, noise: 0.03, bias_rate: 0.0}
