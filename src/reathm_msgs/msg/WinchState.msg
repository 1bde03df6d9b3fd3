# Measured state of one winch (simulator or CAN drive bridge).
# header.stamp: acquisition time of these samples.
std_msgs/Header header
float64 shaft_angle     # rad, theta_s, motor shaft angle
float64 drum_angle      # rad, theta_w, drum angle (positive winding the cable in)
float64 drum_velocity   # rad/s, d theta_w / dt
float64 force           # N, measured cable force f_m (thesis eq. 2.8)
bool fault              # the drive reports a fault
string drive_state      # e.g. CiA 402 state name, or "SIMULATED"
