# One force-allocation solve (J-2 eq. 5 subject to W(eta) f = w_ref).
# header.stamp: the stamp of the w_ref that was allocated.
std_msgs/Header header
bool feasible             # W f = w_ref met exactly (within tolerance) with f inside the bounds
bool slack_active         # the slacked version traded load error for feasibility
bool converged            # Newton met its tolerance before the iteration cap
bool fallback             # no optimum: input rejected (no forces published) or the solver stopped early (its last iterate, inside the bounds, was published)
uint32 iterations         # Newton iterations of this solve
float64 solve_time        # s, wall time of the solve
float64 cost              # g(f*) of J-2 eq. (5)
string[] dof_names        # names of the m controlled DOFs, e.g. [x, y, yaw]
float64[] load_reference  # N or N m, w_ref in the controlled DOFs
float64[] load_error      # N or N m, W f* - w_ref in the controlled DOFs
string message            # why a fallback or slack happened, empty otherwise
