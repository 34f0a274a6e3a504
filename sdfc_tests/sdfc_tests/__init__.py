"""sdfc_tests ROS 2 package."""
