# What one driver node reports of its joints at one 1 ms servo tick: the emulated FPGA board's
# state frame (paper section 5.3, Figure 14), on /sdfc/bus/driver_state.
# Published every `state_every_ticks` ticks and on the 20-tick kinematics grid (section 3.3);
# a per-joint driver sends one joint, a bus driver all seven. The arrays are parallel: element i
# belongs to joint joint_index[i] (name[i]). Rows of sdfc.bus.DRIVER_STATE_FIELDS.

# status bits (sdfc.firmware.status.Status)
uint32 NOT_HOMED=1          # home() not called yet: duty 0
uint32 SETPOINT_MISSING=2   # no (or a non-finite) setpoint this tick: last one held
uint32 WATCHDOG=4           # no fresh setpoint for watchdog_ticks: holding the last Hall position
uint32 DYNAMICS_STALE=8     # M_k/G_k older than dynamics_stale_ticks: last ones kept
uint32 HALL_INVALID=16      # this tick's Hall code is 0 or 7: no motion counted
uint32 HALL_JUMP=32         # this tick's code is an impossible sector jump: no motion counted
uint32 CURRENT_LIMIT=64     # I_total clipped to the motor's rated current
uint32 VOLTAGE_LIMIT=128    # duty clipped to [-1, 1]
uint32 FINAL_APPROACH=256   # final-approach breakaway ramp active
uint32 HOLDING=512          # arrived on the target Hall count, holding
uint32 OVERCURRENT_WARN=1024  # measured current above the limit (counting towards the fault)
uint32 FAULT=2048           # latched fault state, duty 0 (/diagnostics names the fault)
uint32 LINK_ERROR=4096      # (SPI board) the last command frame was rejected
uint32 CALIBRATING=8192     # after home(): duty 0 while the current-sensor offset is measured

std_msgs/Header header      # stamp: the tick's simulated time (tick * 1 ms; /clock's time base)
uint64 tick                 # servo tick [1 ms] in the simulator's current epoch
string[] name               # joint names (J1..J7)
uint8[] joint_index         # 0..6
float64[] q_hall            # joint position counted from the Hall edges [rad]
float64[] qd_filtered       # velocity from the Hall edges through the adaptive LPF, eq. (2) [rad/s]
float64[] i_servo           # I_servo: the velocity loop's current command [A]
float64[] i_sdfc            # I_sdfc: the compensator's current feedforward, eq. (12) [A]
float64[] i_total           # I_total = I_servo + I_sdfc after the current limit [A]
float64[] i_measured        # motor current from the single current sensor, signed [A]
float64[] duty              # PWM duty command [-1, 1]
uint32[] status             # status bits above
