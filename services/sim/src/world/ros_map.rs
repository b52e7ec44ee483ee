//! ROS map_server maps.
