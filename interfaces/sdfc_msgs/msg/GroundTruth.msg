# The simulated arm's true state (evaluation only: no control code subscribes), on
# /sdfc/sim/ground_truth every `ground_truth_every_ticks` ticks.

std_msgs/Header header      # stamp: the tick's simulated time (tick * 1 ms)
uint64 tick                 # servo tick [1 ms]
string[] name               # joint names (J1..J7)
float64[] q                 # joint (link-side) angle [rad]
float64[] qd                # joint velocity [rad/s]
float64[] i_motor           # true motor phase current, signed [A]
float64[] tau_motor         # motor torque referred to the joint side (k_t * i * gear ratio) [N m]
