"""RaCI-Net in PyTorch: tensors only (no file I/O, no gtsam, no hybrid).

One file per box of the paper's figure: the radar encoder (the interface ``radar_encoder``; the
encoders in ``radar_encoders/``, chosen by ``model.radar_encoder``: Under the Radar's UNet,
``keypoints`` spatial softmax and matcher, ``kabsch`` weighted SVD, post-processor),
``camera_encoder`` (RAFT-style, with ``correlation`` and ``update``), ``imu_encoder``,
``fusion``, ``temporal``, ``heads``; ``losses``; ``raci_net`` wires them (``outputs``: what it
returns and carries); ``config`` holds every size.
"""
