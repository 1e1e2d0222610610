"""Shared test set-up: DDS kept on this machine, each test session on its own ROS domain.

Every process of a test session (the tests and the nodes they start) uses the Fast DDS profile
for full-size images, as the README advises for the tractor: with Fast DDS's default 512 KiB
shared-memory segment a 640x480 image goes over UDP in fragments and best-effort readers lose
many of them.
"""

import atexit
import os
from pathlib import Path
import random
import shutil
import tempfile

from farm_stereo_depth.ros.dds_profile import use_large_images_profile

# Keep discovery on loopback and give every test session its own domain, so that test runs on
# one machine do not see each other's topics.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
os.environ.setdefault('MPLBACKEND', 'Agg')

_PROFILE_DIR = tempfile.mkdtemp(prefix='fastdds_profile_')
atexit.register(shutil.rmtree, _PROFILE_DIR, True)
use_large_images_profile(os.environ, Path(_PROFILE_DIR) / 'fastdds_large_images.xml')


def pytest_sessionstart(session):
    """Compile (or load) the pipeline's kernels once, before any node process needs them.

    The nodes the tests start then load them from numba's disk cache instead of each compiling
    them while a test waits for its first output.
    """
    from farm_stereo_depth.pipeline.params import PipelineParams
    from farm_stereo_depth.pipeline.warmup import warm_up

    for method in ('improved', 'paper'):
        warm_up(PipelineParams.for_method(method))
