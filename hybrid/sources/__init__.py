"""Message sources: a recording as the time-ordered sensor messages of :mod:`hybrid.messages`.

One file per source: :mod:`hybrid.sources.boreas` (a Boreas folder or a bag read in place),
:mod:`hybrid.sources.layout` (a real-radar recording: its scans); a ROS bag as it lies is
:class:`hybrid.ros.bag.BagSource`; any generator of messages is a source too.
"""
