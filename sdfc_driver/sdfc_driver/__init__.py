"""sdfc_driver ROS 2 package."""
