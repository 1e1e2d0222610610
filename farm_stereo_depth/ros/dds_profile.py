"""A Fast DDS profile for full-size images, and how to put it in a process's environment.

With Fast DDS's defaults a shared-memory segment is 512 KiB, smaller than one 640x480 rgb8
image (900 KiB) or depth image (1.2 MiB): such samples go over UDP in fragments, and a
best-effort reader (the sensor-data QoS that drivers and this node use) loses many of them
without anyone counting. This profile gives every participant a 32 MiB shared-memory segment and
4 MiB UDP socket buffers, so that local best-effort image streams arrive whole.

Every process of the graph that sends or receives images (the capture bridge or ``ros2 bag
play``, stereo_depth_node, the navigation nodes) should load it: the segment belongs to the
writer. ``FASTRTPS_DEFAULT_PROFILES_FILE`` names the file (Fast DDS 2.x, ROS 2 Jazzy).
"""

from __future__ import annotations

from collections.abc import MutableMapping
from pathlib import Path

__all__ = ['LARGE_IMAGES_PROFILE_XML', 'PROFILE_ENV', 'use_large_images_profile',
           'write_large_images_profile']

#: The environment variable Fast DDS reads its default XML profile from.
PROFILE_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'

#: The profile (default participant profile: shared memory first, then UDPv4).
LARGE_IMAGES_PROFILE_XML = """\
<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile for full-size camera images on one machine (see
     farm_stereo_depth.ros.dds_profile): a 32 MiB shared-memory segment and 4 MiB UDP socket
     buffers, so that best-effort image topics are not lost in fragments. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shm_large_images</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
      <port_queue_capacity>1024</port_queue_capacity>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>udp_large_images</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="large_images" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>shm_large_images</transport_id>
        <transport_id>udp_large_images</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
"""


def write_large_images_profile(path: str | Path) -> Path:
    """Write the profile to ``path`` and return it."""
    target = Path(path)
    target.write_text(LARGE_IMAGES_PROFILE_XML, encoding='utf-8')
    return target


def use_large_images_profile(env: MutableMapping[str, str], path: str | Path) -> bool:
    """Write the profile to ``path`` and name it in ``env``, unless ``env`` names one already.

    Returns
    -------
    bool
        Whether the profile was put in ``env`` (``False``: a profile was already chosen).

    """
    if env.get(PROFILE_ENV):
        return False
    env[PROFILE_ENV] = str(write_large_images_profile(path))
    return True
