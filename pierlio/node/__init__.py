"""The live ROS 2 node (`pierlio live`): inputs, the estimator thread, outputs, mission and thrusters."""
