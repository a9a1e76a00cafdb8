"""Interop with the robotics toolchain (issue 23): run folders as MCAP (Foxglove), ROS 2 bags and Parquet tables; live Foxglove and ROS 2 (rmw_zenoh) views."""
