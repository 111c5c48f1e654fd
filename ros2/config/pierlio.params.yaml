# Parameters of the pierlio node, in ROS 2's format (read by `pierlio live --config FILE`, validated like the
# rest of the configuration: an unknown key or a bad value is a one-line error naming it). Every parameter is
# spelled out with its default. input: ros (subscribe the topics below) | drivers (VLP-16 over UDP, 3DM-GX5 and
# ZED-F9P over serial ports, see drivers). extrinsics: base_link -> sensor as [x, y, z, roll, pitch, yaw]
# (m, rad), or from_tf_static: true to take them from /tf_static. mission.mission: a built-in mission name
# (square-ccw, square-cw, pier-straight) or a mission YAML file; '' runs without one. thrusters.device: the
# M5Stack's serial port; '' publishes /thrust_command only. Empty strings elsewhere mean "the built-in".
pierlio:
  ros__parameters:
    input: ros
    lidar: points
    estimator_config: ''
    use_gnss: true
    sensor_queue_depth: 100
    topics:
      points: /velodyne_points
      packets: /velodyne_packets
      imu: /imu/data
      gnss: /gnss/fix
      odometry_imu: /odometry/imu
      odometry: /odometry
      path: /path
      map_cloud: /map_cloud
      pose_start_frame: /pose_start_frame
      diagnostics: /diagnostics
      mission_start: /mission/start
      mission_stop: /mission/stop
      estop: /estop
      thrust_command: /thrust_command
    frames:
      map: map
      odom: odom
      base: base_link
      lidar: velodyne
      imu: imu_link
      gnss: gnss_link
      start: start
    extrinsics:
      from_tf_static: false
      lidar: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      imu: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      gnss: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    drivers:
      vlp16_host: 127.0.0.1
      vlp16_port: 2368
      imu_device: ''
      imu_baud: 921600
      imu_configure: true
      imu_rate_hz: 200.0
      gnss_device: ''
      gnss_baud: 460800
      gnss_configure: true
      gnss_rate_hz: 5.0
    rates:
      diagnostics_hz: 1.0
      map_cloud_hz: 0.2
      path_hz: 1.0
      imu_odometry_every: 1
    timeouts:
      imu_s: 0.2
      lidar_s: 0.5
      gnss_s: 3.0
      pose_s: 0.3
    mission:
      mission: ''
      boat_config: ''
      sway_suppression: true
      path_following: true
    thrusters:
      device: ''
      baud: 115200
