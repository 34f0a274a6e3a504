# A driver node's receipt of a trajectory plan (/sdfc/trajectory/plan), on
# /sdfc/trajectory/plan_ack: orchestrators (`sdfc experiment --mode ros`) wait for every joint's
# receipt before they start the clock on a move.

uint64 plan_id              # the plan's id (sdfc.plan.pack)
uint8[] joint_index         # the joints (0..6) of the driver node that received it
