# Parameters of the pierlio node, in ROS 2's format (read by `pierlio live --config FILE`, validated like
# the rest of the configuration: an unknown key is an error). Topic names follow the recording defaults.
pierlio:
  ros__parameters:
    topics:
      packets: /velodyne_packets
      points: /velodyne_points
      imu: /imu/data
      gnss: /gnss/fix
