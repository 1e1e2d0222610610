"""Shared test set-up: DDS kept on this machine, each test session on its own ROS domain."""

import os
import random

# Keep discovery on loopback and give every test session its own domain, so that test runs on
# one machine do not see each other's topics.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
os.environ.setdefault('MPLBACKEND', 'Agg')
