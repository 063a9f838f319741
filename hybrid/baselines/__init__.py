"""Classical (non-learned) baselines: radar ICP odometry (:mod:`hybrid.baselines.radar_icp`)."""
