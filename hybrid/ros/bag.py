"""ROS bags in and out: ROS 1 ``.bag`` files and ROS 2 bag folders (``sqlite3`` ``.db3`` or
``mcap``), read and written with the pure-Python ``rosbags`` package (extra ``[ros]``). The
public names of the bag modules, one concept each:

* :func:`export_bag` (:mod:`hybrid.ros.bag_export`): a Boreas-layout sequence as a bag
  (``hybrid export-bag SEQ OUT``), the files without a message type (ground-truth pose CSVs,
  calibration, ``metadata.yaml``) as ``std_msgs/String`` on ``ros.files_topic``;
* :class:`BagRecording` (:mod:`hybrid.ros.bag_recording`): the bag read in place as a
  recording, what ``hybrid run-sequence BAG`` runs (nothing is written);
* :class:`BagSource` (same module): the bag as one time-ordered stream of sensor messages for
  :class:`hybrid.Estimator`;
* :func:`import_bag` (:mod:`hybrid.ros.bag_import`): a bag written as a Boreas folder, for the
  tools that read folders (training, ``hybrid inspect``);
* :class:`OdometryBagWriter`, :func:`read_odometry_bag`, :func:`write_run_odometry`
  (:mod:`hybrid.ros.odometry_bag`): estimates as ``nav_msgs/Odometry``;
* :func:`is_bag` and the open bag (:mod:`hybrid.ros.bag_files`).

Foreign bags: topics from ``ros.*`` (``--set``), calibration from a Boreas ``calib/`` folder
(``--calib``) when the bag carries none, radar bin size from ``data.radar_range_res_m`` when no
``metadata.yaml`` travels with it.
"""
from hybrid.ros.bag_export import export_bag
from hybrid.ros.bag_files import BagReader, BagWriter, is_bag
from hybrid.ros.bag_import import import_bag
from hybrid.ros.bag_recording import BagRecording, BagSource
from hybrid.ros.odometry_bag import OdometryBagWriter, read_odometry_bag, write_run_odometry

__all__ = ["BagReader", "BagRecording", "BagSource", "BagWriter", "OdometryBagWriter", "export_bag",
           "import_bag", "is_bag", "read_odometry_bag", "write_run_odometry"]
