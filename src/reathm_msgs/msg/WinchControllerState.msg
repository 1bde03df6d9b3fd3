# Internal state of one winch force controller, published every control cycle.
# header.stamp: the stamp of the command computed in this cycle.
std_msgs/Header header
string controller            # active controller: feedforward (7), predictive (17), model_correcting (21)
float64 target_force         # N, f_c
float64 measured_force       # N, f_m
float64 force_error          # N, f_m - f_c
float64 shaft_angle_command  # rad, theta_c
float64 spring_stiffness     # N/rad, k_theta_r in use (estimated or nominal)
float64 spring_offset        # rad, theta_0 in use
float64 prediction_horizon   # s, tau_pred
float64[] model_coefficients # beta_m = [beta_0, beta_sin, beta_cos, beta_sgn] (N)
bool safe_mode               # holding the safe pretension
string reason                # why safe mode is active, empty otherwise
