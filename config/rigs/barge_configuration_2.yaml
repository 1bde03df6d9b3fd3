# Moored barge in the MC-Lab, actuator configuration 2 (thesis section 2.4.2, Table 2.3):
# uncrossed cables, drums in the xz-plane (no cable guide), four J-3 winches with clocksprings.
# Keys are documented in src/reathm_common/reathm_common/rig.py (rig.*) and in the force
# allocation package (allocation.*).
/**:
  ros__parameters:
    rig:
      name: moored_barge_configuration_2
      cable_names: [winch_1, winch_2, winch_3, winch_4]
      controlled_dofs: [x, "y", yaw]   # quoted: a plain y is a boolean to rcl
      force_min: 1.0                 # N, f_min
      force_max: 50.0                # N, f_max
      safe_pretension: 10.0          # N, held on e-stop and on bad input
      # Exit points p_a (Table 2.3, config. 2) and anchors r^b (Table 2.3, configs 1 and 2).
      # Drum and clockspring: r_0 = 60 mm (J-3 II-B), k_theta_r ~ 8 N/rad (J-3 V-B Test 5:
      # 0.056 N = 5 ms * 1.36 rad/s * k_theta_r), no layer growth, zero offset until identified.
      winch_1:
        exit_point: [4.07, 3.05, 0.0]
        anchor: [0.18, 0.95, 0.0]
        drum_radius: 0.06
        drum_radius_growth: 0.0
        spring_stiffness: 8.0
        spring_offset: 0.0
      winch_2:
        exit_point: [4.07, -3.18, 0.0]
        anchor: [0.18, -0.95, 0.0]
        drum_radius: 0.06
        drum_radius_growth: 0.0
        spring_stiffness: 8.0
        spring_offset: 0.0
      winch_3:
        exit_point: [-4.07, 3.18, 0.0]
        anchor: [-0.18, 0.95, 0.0]
        drum_radius: 0.06
        drum_radius_growth: 0.0
        spring_stiffness: 8.0
        spring_offset: 0.0
      winch_4:
        exit_point: [-4.07, -3.05, 0.0]
        anchor: [-0.18, -0.95, 0.0]
        drum_radius: 0.06
        drum_radius_growth: 0.0
        spring_stiffness: 8.0
        spring_offset: 0.0
    # Cable cost of J-2 eq. (5): sum (f_i - f0_i)^2 / alpha^2 - c1 log(f_i - f_min)
    # - c2 log(f_max - f_i), with the values of J-2 section 4.1.4.
    allocation:
      preferred_force: 10.0          # N, f0
      alpha: 20.0                    # N
      c1: 0.1
      c2: 0.1
      # Slacked version (J-1, DESIGN.md): an infeasible w_ref yields the nearest achievable
      # load with forces inside the bounds, and is reported, instead of a failed solve.
      # Equal weights kappa on surge, sway and yaw; a feasible w_ref is met to ~1e-3 N.
      slack:
        enabled: true
        weights: [1.0, 1.0, 1.0]
