"""farm_stereo_depth: stereo depth for farm-road navigation.

Subpackages
-----------
pipeline
    The improved-SIFT depth pipeline of Yao et al.: numpy and OpenCV only, no ROS.
synthetic
    Farm-road stereo scenes with exact ground truth, for tests and evaluation.
ros
    The ROS 2 layer: message conversion at the edge, stamp sync, diagnostics and the node.
bag
    rosbag2 reading, writing, replay and offline processing through the rosbags library.
cli
    The ``farm-stereo`` command.
"""

__version__ = '0.1.0'
