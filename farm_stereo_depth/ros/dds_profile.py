"""A Fast DDS profile for full-size images, and how to put it in a process's environment.

With Fast DDS's defaults a shared-memory segment is 512 KiB, smaller than one 640x480 rgb8
image (900 KiB) or depth image (1.2 MiB): such samples go over UDP in fragments, and a
best-effort reader (the sensor-data QoS that drivers and this node use) loses many of them
without anyone counting. This profile gives every participant a 32 MiB shared-memory segment and
4 MiB UDP socket buffers, so that local best-effort image streams arrive whole.

It also announces each participant every second instead of every 3 s. A process started next
to running ones (the node beside the capture bridge) sometimes does not hear their first
answer and learns of them only at their next announcement: in 3-4 of 8 starts of two plain
rclpy processes on the AMD EPYC VM, matched 1.5 s later instead of at once; with the early one
announcing every second, 0.55 s later. The announcement is a few hundred bytes.

Every process of the graph that sends or receives images (the capture bridge or ``ros2 bag
play``, stereo_depth_node, the navigation nodes) should load it: the segment belongs to the
writer. ``FASTRTPS_DEFAULT_PROFILES_FILE`` names the file (Fast DDS 2.x, ROS 2 Jazzy).

The package's own processes (the nodes, ``farm-stereo bag play``, the demo) load it themselves
(:func:`use_in_this_process`) unless the user chose Fast DDS's transports (one of
:data:`TRANSPORT_ENVS` set), another RMW is in use, or ``FARM_STEREO_DEPTH_TRANSPORT=stock``.
"""

from __future__ import annotations

from collections.abc import Mapping, MutableMapping
from pathlib import Path

__all__ = ['BUILTIN_TRANSPORTS_ENV', 'CHOICE_ENV', 'LARGE_IMAGES_PROFILE_XML', 'PROFILE_ENV',
           'TRANSPORT_ENVS', 'TRANSPORT_MODES', 'set_transport', 'use_in_this_process',
           'use_large_images_profile', 'user_choice', 'write_large_images_profile']

#: The environment variable Fast DDS reads its default XML profile from.
PROFILE_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
#: Fast DDS's choice of built-in transports (``DEFAULT``, ``LARGE_DATA``, ...).
BUILTIN_TRANSPORTS_ENV = 'FASTDDS_BUILTIN_TRANSPORTS'
#: ``stock`` keeps Fast DDS's default transports in the package's processes.
CHOICE_ENV = 'FARM_STEREO_DEPTH_TRANSPORT'
#: Every environment variable by which a user chooses Fast DDS's transports.
TRANSPORT_ENVS = (PROFILE_ENV, 'FASTDDS_DEFAULT_PROFILES_FILE', BUILTIN_TRANSPORTS_ENV)
#: Transport settings of a process: Fast DDS's defaults, its LARGE_DATA built-ins, the
#: large-images profile of this module, or nothing set (the package's processes then take the
#: profile themselves, see :func:`use_in_this_process`).
TRANSPORT_MODES = ('stock', 'large_data', 'profile', 'default')

#: The profile (default participant profile: shared memory first, then UDPv4).
LARGE_IMAGES_PROFILE_XML = """\
<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile for full-size camera images on one machine (see
     farm_stereo_depth.ros.dds_profile): a 32 MiB shared-memory segment and 4 MiB UDP socket
     buffers, so that best-effort image topics are not lost in fragments, and an announcement
     every second, so that a process started later finds this one sooner. -->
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
      <builtin>
        <discovery_config>
          <leaseAnnouncement>
            <sec>1</sec>
            <nanosec>0</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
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


def set_transport(env: MutableMapping[str, str], mode: str, profile_path: str | Path) -> None:
    """Put the transport settings ``mode`` (one of :data:`TRANSPORT_MODES`) in ``env``.

    ``stock`` removes every transport variable (and keeps the package's processes from taking
    the profile), ``large_data`` sets ``FASTDDS_BUILTIN_TRANSPORTS=LARGE_DATA``, ``profile``
    writes the large-images profile to ``profile_path`` and names it, ``default`` removes every
    variable. Used by the measurements of the README's transport table.
    """
    if mode not in TRANSPORT_MODES:
        msg = f'transport mode must be one of {", ".join(TRANSPORT_MODES)}, got {mode!r}'
        raise ValueError(msg)
    for name in (*TRANSPORT_ENVS, CHOICE_ENV):
        env.pop(name, None)
    if mode == 'stock':
        env[CHOICE_ENV] = 'stock'
    elif mode == 'large_data':
        env[BUILTIN_TRANSPORTS_ENV] = 'LARGE_DATA'
    elif mode == 'profile':
        env[PROFILE_ENV] = str(write_large_images_profile(profile_path))


_FAST_DDS_RMWS = ('', 'rmw_fastrtps_cpp', 'rmw_fastrtps_dynamic_cpp')


def _profile_file() -> Path:
    import os
    import tempfile

    base = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    for folder in (Path(base) / 'farm_stereo_depth', Path(tempfile.gettempdir())):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            path = folder / 'fastdds_large_images.xml'
            if not path.exists() or path.read_text(encoding='utf-8') != LARGE_IMAGES_PROFILE_XML:
                tmp = path.with_name(f'.{path.name}.{os.getpid()}')
                tmp.write_text(LARGE_IMAGES_PROFILE_XML, encoding='utf-8')
                tmp.replace(path)  # atomic: another process may read it now
            return path
        except OSError:
            continue
    msg = 'no folder to write the Fast DDS profile to'
    raise OSError(msg)


def user_choice(env: Mapping[str, str]) -> str | None:
    """Say how the user chose the transports in ``env``; None when they did not."""
    chosen = [name for name in TRANSPORT_ENVS if env.get(name)]
    if chosen:
        return f'Fast DDS transports as set by {chosen[0]}'
    if env.get('RMW_IMPLEMENTATION', '') not in _FAST_DDS_RMWS:
        return f'{env["RMW_IMPLEMENTATION"]} with its own transports'
    if env.get(CHOICE_ENV, '').strip().lower() == 'stock':
        return f"Fast DDS's default transports ({CHOICE_ENV}=stock)"
    return None


def use_in_this_process(env: MutableMapping[str, str] | None = None) -> str:
    """Give this process the large-images profile, unless the user chose otherwise.

    Call it before ``rclpy.init`` (Fast DDS reads the variable when the first participant is
    made). Returns one line saying which transports the process uses, for its log.
    """
    import os

    target = os.environ if env is None else env
    chosen = user_choice(target)
    if chosen is not None:
        return chosen
    try:
        target[PROFILE_ENV] = str(_profile_file())
    except OSError as exc:
        return f"Fast DDS's default transports (the large-images profile: {exc})"
    return (f'the large-images Fast DDS profile ({CHOICE_ENV}=stock keeps the default '
            f'transports)')
