"""curlnav.ros: ROS interop through bag files, with no ROS installation (the `rosbags` library).

- `export`: a curlnav run log (MCAP, JSON) -> a rosbag2 (MCAP storage, CDR) of standard
  messages, frames and stamps as REP 103/105 (`curlnav log export LOG --ros2 DIR`);
- `bags`: opening a ROS 1 or ROS 2 bag, checking its topics and types, one-line errors;
- `bagreplay`: perception and a planner run open-loop over a bag's scans and odometry
  (`curlnav bag-replay`);
- `msgs`: building the standard messages for a ROS 1 or a ROS 2 type store.
"""
