data:
  # Reader output sizes; the model's input sizes (model.radar_px ...) must be the same.
  radar_cart_px: 256
  radar_cart_res_m: 0.5
  camera_height: 256
  camera_width: 320
  imu_samples: 48
  window: 4
model:
  # CPU scale (see benchmarks/bench_network.py). Input sizes must equal the data section.
  radar_px: 256
  radar_res_m: 0.5
  camera_height: 256
  camera_width: 320
  imu_samples: 48
  use_radar: true
  use_camera: true
  use_imu: true
  radar_encoder: under_the_radar          # network/radar_encoders/ (the one there)
  radar_feature_dim: 128
  radar_unet_channels: [4, 8, 16, 32]    # 60 descriptor channels
  radar_patch_px: 16                      # 256 keypoints
  radar_match_temperature: 0.01
  radar_match_stride: 2                   # match against a 128 x 128 map
  radar_match_chunk: 64
  radar_desc_proj_channels: 4
  radar_max_range_m: 0.0                  # keypoints beyond this range get weight 0 (0: no mask);
                                          # the simulated radar reaches 68 m (272 bins x 0.25 m)
  radar_inlier_hidden_dim: 16             # inlier classifier (pose_prior: imu_radar)
  camera_encoder_channels: [16, 24, 32]
  camera_fmap_dim: 64
  camera_hidden_dim: 32
  camera_context_dim: 32
  camera_motion_dim: 32
  camera_corr_levels: 3
  camera_corr_radius: 2
  camera_iters: 3
  camera_pool_hw: [4, 4]
  camera_feature_dim: 128
  missing_camera: learned
  imu_hidden_dim: 64
  imu_layers: 1
  fusion: two_stage
  attention_hidden_dim: 64
  temporal_hidden_dim: 128
  temporal_layers: 1
  pose_head_hidden_dim: 64
  pose_prior: none                        # none (the paper) | imu | imu_radar: the head refines a
                                          # gyro rotation (+ radar inlier translation), network/prior.py
  pose_prior_refine_rotation: true        # false: the prior's (gyro) rotation is kept as it is
  radar_prior_translation: votes          # imu_radar: votes (match consensus, network/inliers.py) |
                                          # correlation (dense scan correlation at the gyro's yaw,
                                          # network/radar_correlation.py; the shipped model's)
  radar_correlation_max_shift_m: 12.0     # the largest translation per frame it searches [m]
  covariance: diag
  covariance_head_hidden_dim: 64
  log_var_min: -12.0
  log_var_max: 4.0
  covariance_sigma_scale: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]  # [x, y, z, roll, pitch, yaw] sigma factors, fitted on validation (benchmarks/calibrate_covariance.py)
train: {}  # hybrid/train/config.py TrainConfig: paper defaults (Adam 1e-4, batch 8, 15 epochs,
  # MSE warm-up 5 epochs then Gaussian NLL); CPU budgets cap train.max_windows_per_epoch.
  # Staged training: train.init_from=[runs/imu/best.pt] starts the encoders (train.init_modules)
  # from single-sensor runs; docs/RESULTS.md lists the recipes that were measured.
  # train.aux_radar_match_weight=1.0 adds the radar correspondence loss (not in the paper; the
  # matcher learns from it on CPU budgets where the SVD loss alone taught it nothing).
  # train.stage=heads trains fusion, temporal, heads and the radar inlier classifier on cached
  # frozen encoder outputs (hybrid/train/heads_stage.py); train.lr_warmup_steps warms the LR up.
graph:  # factor graph (graphs/config.py GraphConfig; defaults shown)
  # IMU noise, datasheet units (automotive MEMS, Bosch BMI088 class)
  accel_noise_density: 2.0e-3       # m/s^2/sqrt(Hz)
  gyro_noise_density: 2.5e-4        # rad/s/sqrt(Hz)
  accel_bias_random_walk: 5.0e-4    # m/s^3/sqrt(Hz)
  gyro_bias_random_walk: 2.0e-5     # rad/s^2/sqrt(Hz)
  integration_sigma: 1.0e-4
  imu_max_gap_s: 0.05
  imu_gap_velocity_sigma_mps: 5.0
  prior_rot_sigma_rad: 1.0e-3
  prior_tilt_sigma_rad: 0.1         # roll/pitch of the first state with the IMU (gravity observes
                                    # them); null: prior_rot_sigma_rad (a surveyed start)
  prior_pos_sigma_m: 1.0e-2
  prior_vel_sigma_mps: 0.1
  prior_acc_bias_sigma_mps2: 0.1
  prior_gyro_bias_sigma_rps: 5.0e-3
  gnss_sigma_m: null                # null: each fix's own sigma
  gnss_lever_arm_m: [0.0, 0.0, 0.0] # antenna in the body frame
  gnss_attach: interpolated         # interpolated | nearest_state
  gnss_max_offset_s: 0.05
  gnss_gate_chi2: 21.1              # innovation gate (chi-square, 3 dof); 0 = off
  gnss_gate_max_consecutive: 3      # re-acquire after this many rejected fixes in a row agree on a drift
  robust_kernel: none               # none | huber | cauchy (on the learned factors)
  robust_k: 1.345
  learned_cov_scale: 1.0
  learned_sigma_floor_rot_rad: 0.0
  learned_sigma_floor_trans_m: 0.0
  between_sigma_z_m: 0.3            # planar front ends (a radar): z of each relative pose left to
  between_sigma_tilt_rad: 0.05      # the IMU, and roll/pitch; null keeps the front end's own
  learned_error_correlation: 0.0    # share c of each learned covariance that is correlated in time
  learned_error_time_constant_s: 2.0  # tau of that share (Gauss-Markov error states; 0 c: none)
                                    # with c > 0, set batch_init_lag_s ~10 (full ISAM2 ~5x slower)
  solver: incremental               # batch | incremental
  batch_init: incremental           # batch LM starts from: incremental (an ISAM2 pass) | composed
  batch_init_lag_s: 0.0             # window of that ISAM2 pass [s]; 0: full (long drives: e.g. 10)
  lm_max_iterations: 100
  lm_relative_error_tol: 1.0e-6
  lm_absolute_error_tol: 1.0e-6
  isam2_relinearize_threshold: 0.01
  isam2_relinearize_skip: 1
  isam2_extra_updates: 0
  fixed_lag_s: 0.0                  # 0: full ISAM2
  compute_covariances: true
sim:  # simulator (hybrid/sim/config.py SimConfig; defaults shown, CPU-sized sensors)
  seed: 0
  strength: 1.0          # weather strength 0..2
  workers: 2             # processes rendering radar/camera of one sequence
  radar: {range_res_m: 0.25, range_bins: 272}
  camera: {width: 320, height: 256}
  imu:                   # automotive MEMS, datasheet units
    gyro_noise_density_dps_rthz: 0.014
    gyro_bias_init_dps: 0.05
    gyro_bias_rw_dps_rts: 0.001
    accel_noise_density_ug_rthz: 175.0
    accel_bias_init_mg: 5.0
    accel_bias_rw_mps2_rts: 0.0005
  gnss: {rate_hz: 2.0, sigma_horizontal_m: 1.0, sigma_vertical_m: 2.0, bias_rw_m_rts: 0.02,
         lever_arm_b_m: [0.0, 0.4, 1.3], outages: []}
  faults: {}
