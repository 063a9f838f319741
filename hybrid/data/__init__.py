"""hybrid/data: the Boreas reader (and the writers the simulator uses).

Modules (import from them directly; this package imports nothing, so that ``hybrid.data.config``
stays cheap and torch is only loaded by ``dataset``):

* ``config``   DataConfig (sizes, IMU file/gravity, pose frame, gap bounds)
* ``poses``    PoseTable, read_pose_csv, write_pose_csv
* ``calib``    Calibration, read_calibration, write_calibration, read_matrix
* ``radar``    RadarScan, encode_radar_png, decode_radar_png, polar_to_cartesian
* ``camera``   read_camera_png, write_camera_png
* ``imu``      ImuData, read_imu_csv, write_imu_csv, to_body, from_body, resample_imu, slice_imu
* ``gnss``     GnssFixes, read_gnss_csv, write_gnss_csv
* ``sequence`` BoreasSequence, find_sequences
* ``frames``   EstimationFrame, build_frames, GapWarning
* ``dataset``  FrameWindowDataset, collate (torch)
* ``fileio``   atomic writes, stamp parsing, numeric CSV tables (file-boundary helpers)
"""
