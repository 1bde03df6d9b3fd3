# Surge decay test of the moored barge (C-2 section 3, Fig. 9 stiffnesses): the barge is held
# at x = 0.2 m, released, and decays towards the mooring equilibrium at the origin.
# Use together with config/rigs/barge_configuration_2.yaml.
/**:
  ros__parameters:
    experiment:
      name: barge_surge_decay
      duration: 60.0                  # s after release

    # Numerical substructure: linear mooring of C-2 eq. (1), no excitation (decay test).
    numerical:
      mooring:
        model: linear
        stiffness: [16.0, 30.0, 12.0] # k_x N/m, k_y N/m, k_psi N m/rad (C-2 Fig. 9)
      excitation:                     # C-2 eq. (13), off for a decay test
        enabled: false
        frequency: 0.2                # w0, Hz
        amplitude: [1.0, 1.0, 0.5]    # N, N, N m
        phase: [0.0, 0.0, 0.0]        # rad

    # Delay compensation of w_I (J-3 III-4 eqs. 14-16, N = 23, p = 3 as in J-3 V).
    load_reference:
      window: 23
      order: 3
      sample_period: 0.005            # s, the 200 Hz pose rate (also sets the pose velocity
                                      # gap of numerical_substructure: 5 periods)
      # Loop delay estimate: mocap delay 0.010 + the hops + servo tau_cs 0.015. With
      # horizon_from_stamps the horizon follows the loop's delay as the stamps measure it
      # (reathm_numerical.measured_horizon): the median age of winch_1's theta_c at its drive
      # plus the drives' servo delay, so one file predicts what each transport takes (C-2 eq.
      # (12): each ms short of the delay is -16 N s/m per s of surge damping).
      horizon: 0.030
      # On: the same file gives the twin's damping over DDS and in-process (measured
      # 2026-12-18 with the graph's messages as CDR bytes, bench/loop.py: the extra theta_c
      # subscription costs no loop timing any more).
      horizon_from_stamps:
        enabled: true
        actuator_delay: 0.015         # s, tau_cs of the drives (J-3 V-B: ~15 ms)
      gap_factor: 1.5

    # Winch force control (J-3). The predictive feedforward (17) compensates the position
    # feedforward delay between the command and the shaft acting on it: the command's
    # transport and the servo delay tau_cs = 15 ms (tau_pred counts from the command time; the
    # controller adds the age of its newest drum sample). tau_pred = 18.0 ms as tuned by decay
    # tests (thesis 2.1.3, verification steps 3 and 5) at the command delay below: in-process
    # damping -0.3 % against the twin's; 17.8 ms gave +4.8 %, 18.2 ms -5.4 % (J-3 Remark 1:
    # ~413 N s/m per second of mismatch in surge).
    winch_controller:
      controller: predictive
      prediction:
        horizon: 0.0180               # s, tau_pred: command transport + tau_cs + fit lag

    # The in-process loop (reathm_sim.hybrid_loop: the ROS-free `make demo`, design studies):
    # the transport delays the DDS graph adds, as its stamps measure them. The graph takes
    # pose acquisition -> theta_c at the drive 12.3-12.4 ms median (bench/loop.py, the demo
    # reports; 2026-12-18), of which 10 ms are the mocap delay: f_c reaches the winch
    # controllers 1.6-2.2 ms after the pose is delivered (their hop timing), theta_c the
    # drive 0.3-0.5 ms after the controller computed it.
    in_process:
      pipeline_delay: 0.0019          # s, pose delivered -> f_c at the winch controllers
      command_delay: 0.0004           # s, theta_c computed -> at the drive

    # Simulator: stands for the basin, barge, cables, winches, load cells and motion capture.
    sim:
      step: 0.001                     # s, fixed RK4 step (<= 1 ms)
      publish_rate: 200.0             # Hz, winch state publication
      seed: 1
      initial_pose: [0.2, 0.0, 0.0]   # x m, y m, yaw rad: the decay offset, held until release
      initial_pretension: 10.0        # N, = rig.safe_pretension
      platform:
        mass: 15.35                   # kg, ballasted barge (C-2 section 2.1)
        # m (L^2 + B^2) / 12 with L = 2.0 m, B = 0.45 m (C-2 Table 1): mass evenly spread.
        yaw_inertia: 5.38             # kg m^2
        # Draft T = m / (rho L B) = 17 mm. Surge: 5 % of m (slender hull rule of thumb);
        # sway: strip theory rho pi T^2 / 2 per metre gives ~0.9 kg, rounded up to 1.5 kg
        # for the low-frequency limit; yaw: a_v L^2 / 12 (strip theory of a_v x^2).
        added_mass: [0.77, 1.5, 0.5]  # kg, kg, kg m^2
        # Linear hydrodynamic damping, assumed (C-2 identified it but does not publish it):
        # about 5 % of critical in surge, 10 % in sway and yaw at the C-2 Fig. 9 stiffnesses.
        damping: [1.6, 4.5, 1.7]      # N s/m, N s/m, N m s/rad
      winch:                          # true plants (J-3 eqs. 1-5) vs the rig's nominal values
        # The barge rig's winches as the loop issue specifies them: servo pure delay,
        # clockspring, drum radius, straight cable. The further J-3 terms (drum inertia,
        # viscous and Coulomb damping, angle-dependent force) are zero here; the 1-DOF rig
        # scenarios (config/scenarios/) exercise them with the model-correcting controller.
        servo_delay: 0.015            # s, tau_cs (J-3 V-B: ~15 ms)
        drum_inertia: 0.0             # kg m^2, I_w
        viscous_damping: 0.0          # N m s/rad, c_w
        coulomb_damping: 0.0          # N m, c_s
        angle_force: [0.0, 0.0]       # N, f_2 = k_1 sin(theta_w) + k_2 cos(theta_w)
        spring_stiffness_scale: 1.0   # true k_theta / nominal
        spring_offset_error: 0.0      # rad
        spring_stiffness_rate: 0.0    # N/rad per s
        spring_offset_rate: 0.0       # rad/s
        drum_radius_scale: 1.0
        drum_radius_growth_error: 0.0 # m/rad
      load_cell:                      # eq. 2.8
        scale_error: 0.0              # alpha
        bias: 0.0                     # N, beta
        noise: 0.02                   # N, std of eps
        bias_rate: 0.0                # N/s
      mocap:
        rate: 200.0                   # Hz
        delay: 0.010                  # s, acquisition to delivery
        position_noise: 2.0e-4        # m, std
        angle_noise: 5.0e-4           # rad, std
      encoder:
        counts_per_revolution: 0      # 0 = ideal encoders
