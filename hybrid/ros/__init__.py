"""ROS bag input and output (optional extra ``[ros]``: the pure-Python ``rosbags`` package).

* :mod:`hybrid.ros.config`: topics, frame ids and the UTM zone (``ros:`` config section);
* :mod:`hybrid.ros.messages`: sensor messages <-> the project's types;
* :mod:`hybrid.ros.bag`: the public names of the bag modules: ``export_bag`` (a Boreas folder
  as a bag), ``BagRecording`` (a bag read in place, what ``hybrid run-sequence BAG`` runs),
  ``BagSource`` (the bag as a stream of sensor messages for :class:`hybrid.Estimator`),
  ``import_bag`` (a bag written as a Boreas folder) and ``OdometryBagWriter`` (estimates as
  ``nav_msgs/Odometry``);
* :mod:`hybrid.ros.utm`: WGS84 <-> UTM for ``sensor_msgs/NavSatFix``.
"""
