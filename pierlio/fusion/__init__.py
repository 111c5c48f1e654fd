"""The GTSAM back end of the LiDAR-inertial estimator.

``params`` (the configuration, units in names), ``preintegration`` (raw IMU arrays to a
PreintegratedCombinedMeasurements between two instants, through the IMU's mount), ``smoother`` (iSAM2 over
keyframe pose/velocity/bias and the optional T_ENU_L), ``gnss`` and ``alignment`` (the lever-arm GNSS factor,
the screening of fixes, the closed-form start of T_ENU_L), ``gating`` (the chi-square innovation gate for any
factor), ``noise`` (checked conversions to GTSAM types), ``records`` and ``errors``.
"""
