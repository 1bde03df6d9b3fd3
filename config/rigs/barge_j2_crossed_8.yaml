# Moored barge of J-2 section 4 with EIGHT cables: two sets of four of J-2's crossed class
# (Table 4, "Crossed Configuration" column), for the loop benchmark at 4 and 8 winches.
#
# What J-2 gives and what is added here. J-2's barge case has n = 4 cables, m = 3 controlled
# DOFs (section 4.1.1: eta_3 = (x, y, psi), "four actuators (n = 4)"); Table 4 lists one
# 4-cable optimum per prioritisation and class. No 8-cable configuration is in the thesis.
# This rig installs two of Table 4's crossed optima side by side on J-2's four fairleads:
#
#   winch_1..4: Prioritisation 2 (kappa_x = 4, kappa_y = 1, "in line with the considered test
#               case", 4.2), crossed optimum (x_act, y_act) = (8, -3.22): on Lambda_2 of eq.
#               (11), l_pa = 11.25 - y_act = 14.47 (eq. (13));
#   winch_5..8: Prioritisation 1 (kappa_x = kappa_y = 1), crossed optimum (6.78, -3.25): on
#               Lambda_3, l_pa = 22.5 - x_act = 15.72.
#
# Exit points from (x_act, y_act) by eq. (9): p_a1 = (x, y, -z_c), p_a2 = (x, -y, z_c),
# p_a3 = (-x, -y, -z_c), p_a4 = (-x, y, z_c), with z_c = 0.025 m since y_act <= 0 (eq. (12),
# crossed: cable 1 crosses cable 2 and cable 3 cable 4, 2.5 cm apart in z). Anchors r_i^b:
# Table 2 (a) in J-2's order, cable i of each set on fairlead i (winch_k and winch_k+4 share
# one). The same points come out of reathm_allocation.placement (WallPlacement.exit_points
# of config/placement/j2_barge.yaml at l_pa = 14.47 and 15.72; test/test_rig_eight_cables.py
# checks it).
#
# Why Prioritisation 1 for the second set: of the crossed optima of Table 4 added to the test
# case's, it gives the lowest global measure k of J-2 eq. (7) under Prioritisation 2 (73.0,
# against 98.8 with Prioritisation 3's; coarse grid: 0.5 m cells, 10 deg yaw, 16 boundary
# poses); N_req of eq. (14) stays wrench feasible for W_req of eq. (15) (Proposition 1,
# smallest margin 15.0 N) and Algorithm 1 keeps 10.6 mm (> delta_lim 5 mm) between cables of
# different fairleads (all at the coarse grid's check poses). Two cables of one fairlead meet
# there by construction (Algorithm 1 would flag them): on a real barge they need a double
# fairlead. The two sets' exit points are 1.2 m apart along the walls.
#
# Winches, drums, clocksprings, cable bounds, safe pretension and cost: as the 4-winch rig
# (config/rigs/barge_configuration_2.yaml); J-2 4.1.4 gives the same f_min, f_max and cost.
/**:
  ros__parameters:
    rig:
      name: moored_barge_j2_crossed_8
      cable_names: [winch_1, winch_2, winch_3, winch_4, winch_5, winch_6, winch_7, winch_8]
      controlled_dofs: [x, "y", yaw]   # J-2 4.1.1, m = 3 (quoted: a plain y is a boolean)
      force_min: 1.0                 # N, f_min (J-2 4.1.4)
      force_max: 50.0                # N, f_max
      safe_pretension: 10.0          # N, held on e-stop and on bad input
      # Set 1: Table 4, Prioritisation 2, crossed, (x_act, y_act) = (8, -3.22).
      winch_1:
        exit_point: [8.0, -3.22, -0.025]
        anchor: [0.175, 0.95, 0.0]
        drum_radius: 0.06
        drum_radius_growth: 0.0
        spring_stiffness: 8.0
        spring_offset: 0.0
      winch_2:
        exit_point: [8.0, 3.22, 0.025]
        anchor: [0.175, -0.95, 0.0]
        drum_radius: 0.06
        drum_radius_growth: 0.0
        spring_stiffness: 8.0
        spring_offset: 0.0
      winch_3:
        exit_point: [-8.0, 3.22, -0.025]
        anchor: [-0.175, -0.95, 0.0]
        drum_radius: 0.06
        drum_radius_growth: 0.0
        spring_stiffness: 8.0
        spring_offset: 0.0
      winch_4:
        exit_point: [-8.0, -3.22, 0.025]
        anchor: [-0.175, 0.95, 0.0]
        drum_radius: 0.06
        drum_radius_growth: 0.0
        spring_stiffness: 8.0
        spring_offset: 0.0
      # Set 2: Table 4, Prioritisation 1, crossed, (x_act, y_act) = (6.78, -3.25).
      winch_5:
        exit_point: [6.78, -3.25, -0.025]
        anchor: [0.175, 0.95, 0.0]
        drum_radius: 0.06
        drum_radius_growth: 0.0
        spring_stiffness: 8.0
        spring_offset: 0.0
      winch_6:
        exit_point: [6.78, 3.25, 0.025]
        anchor: [0.175, -0.95, 0.0]
        drum_radius: 0.06
        drum_radius_growth: 0.0
        spring_stiffness: 8.0
        spring_offset: 0.0
      winch_7:
        exit_point: [-6.78, 3.25, -0.025]
        anchor: [-0.175, -0.95, 0.0]
        drum_radius: 0.06
        drum_radius_growth: 0.0
        spring_stiffness: 8.0
        spring_offset: 0.0
      winch_8:
        exit_point: [-6.78, -3.25, 0.025]
        anchor: [-0.175, 0.95, 0.0]
        drum_radius: 0.06
        drum_radius_growth: 0.0
        spring_stiffness: 8.0
        spring_offset: 0.0
    # Cable cost of J-2 eq. (5) with the values of J-2 section 4.1.4, as the 4-winch rig.
    allocation:
      preferred_force: 10.0          # N, f0
      alpha: 20.0                    # N
      c1: 0.1
      c2: 0.1
      # Slacked version (J-1, DESIGN.md), equal weights on surge, sway and yaw.
      slack:
        enabled: true
        weights: [1.0, 1.0, 1.0]
