"""The capture bridge's parts: video sources, pair grabbing, settings and diagnostics.

:mod:`.sources`, :mod:`.grabber` and :mod:`.config` import OpenCV only, not ROS; the node itself
is :mod:`farm_stereo_depth.ros.capture_bridge_node`. Submodules are imported on their own.
"""

__all__: list[str] = []
