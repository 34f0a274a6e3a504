"""sdfc_sim ROS 2 package."""
