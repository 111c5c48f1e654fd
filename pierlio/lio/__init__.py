"""The LiDAR-inertial estimator's front end and orchestration.

Front end (one module each): ``imu_buffer`` (time-ordered IMU arrays), ``propagation`` (strapdown from a
state through the IMU to any instants), ``deskew`` (each point moved to the sweep's reference instant),
``local_map`` and ``registration`` (kiss-icp scan-to-map with the IMU-predicted pose as the initial guess),
``degeneracy`` (point-to-plane information, degenerate directions, factor covariance) and ``so3``
(vectorized rotation helpers). ``estimator`` ties them to the fusion back end.
"""
