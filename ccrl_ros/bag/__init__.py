"""Recording and reading rosbag2 (MCAP) bags; nothing in this package imports rclpy.

* ``writer``  -- ``BagWriter``: one ``.mcap`` plus ``metadata.yaml``, flushed so that a killed
  recorder leaves a bag readable up to its last flush (layout and guarantees documented there).
* ``salvage`` -- ``repair_bag`` / ``salvage_to``: make such a bag complete again
  (``ccrl bag-repair``).
* ``reader``  -- ``open_bag`` / ``iter_messages`` / ``bag_info``: the analysis side's entry
  point, with one-line ``BagError``s and warnings for salvaged bags.
* ``types``   -- message definitions and RIHS01 hashes, including the service event types
  shipped in ``_srv_event_defs.py`` so that no ROS installation is needed.

The modules are imported explicitly (``from ccrl_ros.bag.reader import open_bag``) so that the
recorder does not pay for the reader and vice versa.
"""
