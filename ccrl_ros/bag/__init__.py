"""Recording and reading rosbag2 (MCAP) bags; nothing in this package imports rclpy.

* ``writer``  -- ``BagWriter``: one ``.mcap`` (``mcap``'s Writer, CRCs on) plus
  ``metadata.yaml``, flushed so that a killed recorder leaves a bag readable up to its last
  flush (layout and guarantees documented there).
* ``scan``    -- ``FileScan`` / ``check_bag``: walk an MCAP file record by record (``mcap``'s
  StreamReader), check its CRCs and whether its index agrees with its data.
* ``salvage`` -- ``repair_bag`` / ``salvage_to``: make a killed, damaged or mis-indexed bag
  complete again, its index rebuilt from the data (``ccrl bag-repair``).
* ``reader``  -- ``open_bag`` / ``iter_messages`` / ``bag_info``: the analysis side's entry
  point, with one-line `BagError`s and warnings for salvaged bags.
* ``types``   -- message definitions and RIHS01 hashes, including the service event types
  shipped in ``_srv_event_defs.py`` so that no ROS installation is needed.
* ``decoder`` -- ``DecoderFactory``: for the ``mcap`` library's ``iter_decoded_messages``, decodes
  every topic from its schema's own definition with rosbags' CDR deserializer, the service
  events' ``ros2idl`` included (which mcap-ros2-support cannot decode).

The modules are imported explicitly (``from ccrl_ros.bag.reader import open_bag``) so that the
recorder does not pay for the reader and vice versa.
"""
