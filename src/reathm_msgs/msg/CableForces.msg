# Commanded cable forces f_c = f* of the force allocation (thesis eq. 2.7).
# header.stamp: acquisition time of the pose sample that started the chain.
# header.frame_id: the rig name.
std_msgs/Header header
string[] cable_names   # one per cable, in rig order
float64[] forces       # N, tension of each cable, within [f_min, f_max]
