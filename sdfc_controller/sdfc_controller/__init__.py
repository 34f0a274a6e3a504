"""sdfc_controller ROS 2 package."""
