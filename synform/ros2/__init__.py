"""synform in the ROS 2 world: run folders as rosbag2 (MCAP) bags, and the fleet over
Zenoh in rmw_zenoh's wire format (docs/ros2.md). Needs the ``ros2`` extra (rosbags)."""
