# Command to one winch drive: commanded motor shaft angle theta_c (J-3 eqs. 7, 17, 21).
# header.stamp: acquisition time of the pose sample behind the target force (end-to-end age).
std_msgs/Header header
float64 shaft_angle    # rad, theta_c, positive winding the cable onto the drum
float64 target_force   # N, f_c this command is meant to produce
bool safe_mode         # true while holding the safe pretension (e-stop, stale or bad input)
