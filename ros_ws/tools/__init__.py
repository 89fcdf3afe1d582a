"""Tools around the running suite: the demo, its recorder and analysis, benchmarks.

Importable with ``ros_ws`` on ``sys.path`` (``import tools.bag``):

* :mod:`tools.groundtruth`: where the target really is in each image (shared with the tests).
* :mod:`tools.msgdefs`: ``.msg`` definition texts and type hashes of installed message types.
* :mod:`tools.bag`: a rosbag2 MCAP writer (with ``metadata.yaml``) and reader.
* :mod:`tools.recorder`: an rclpy node that records every topic into a bag.
* :mod:`tools.analysis`: the demo's summary figures from recorded messages (no rclpy).
* :mod:`tools.plots`: the demo's figures in the manner of paper 002 (figures 11 and 13).
* :mod:`tools.demo`: the demo itself (``ros_ws/demo``).
"""
