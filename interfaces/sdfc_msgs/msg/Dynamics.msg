# The normalised joint-space inertia and gravity of eq. (8), computed by kinematics_node every
# 20 ms (section 3.3) from /joint_states, on /sdfc/bus/dynamics; the drivers' SDFC (eq. 12)
# multiplies them by its gains k_a and k_g.

std_msgs/Header header      # stamp: simulated time of the tick whose joint state they were computed from
uint64 tick                 # that tick [1 ms]; drivers apply them from tick + 1
string[] name               # joint names (J1..J7)
int32[] m_k                 # M_k, eq. (8): diagonal inertia, normalised to integers
int32[] g_k                 # G_k, eq. (8): gravity torque, normalised to integers
float64[] q                 # the joint positions they were computed at [rad]
