# RaCI-Net at Boreas scale (GPU). Sizes follow DESIGN §2-§3: Under the Radar at 640 px,
# 0.2384 m/px (Boreas precomputed cartesian), 32 px patches (400 keypoints), UNet 8..128;
# RAFT-small widths; Selective-Sensor-Fusion-like temporal LSTM (2 x 512).
# The data sizes are repeated here because the model's input sizes must equal them.
data:
  radar_cart_px: 640
  radar_cart_res_m: 0.2384
  camera_height: 512   # 2048 x 2448 native, resized (aspect 1.25 vs 1.195)
  camera_width: 640
  imu_samples: 48

model:
  radar_px: 640
  radar_res_m: 0.2384
  camera_height: 512
  camera_width: 640
  imu_samples: 48
  use_radar: true
  use_camera: true
  use_imu: true
  radar_unet_channels: [8, 16, 32, 64, 128]   # 248 descriptor channels
  radar_patch_px: 32
  radar_match_temperature: 0.01
  # Matching against the full 640x640 map costs 400 x 409,600 x 248 MACs per frame and a
  # 248 x 640 x 640 descriptor map per scan (0.4 GB); stride 2 divides both by 4.
  radar_match_stride: 2
  radar_match_chunk: 100
  radar_desc_proj_channels: 8
  radar_feature_dim: 256
  camera_encoder_channels: [32, 64, 96]
  camera_fmap_dim: 128
  camera_hidden_dim: 96
  camera_context_dim: 64
  camera_motion_dim: 80
  camera_corr_levels: 4
  camera_corr_radius: 3
  camera_iters: 8
  camera_pool_hw: [4, 5]
  camera_feature_dim: 256
  missing_camera: learned
  imu_hidden_dim: 128
  imu_layers: 2
  fusion: two_stage
  attention_hidden_dim: 256
  temporal_hidden_dim: 512
  temporal_layers: 2
  pose_head_hidden_dim: 128
  covariance: diag
  covariance_head_hidden_dim: 128
  log_var_min: -12.0
  log_var_max: 4.0
  covariance_sigma_scale: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]  # [x, y, z, roll, pitch, yaw] sigma factors, fitted on validation (benchmarks/calibrate_covariance.py)
