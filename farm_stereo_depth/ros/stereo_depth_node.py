"""stereo_depth_node: synchronized rectified stereo images in, depth, points and diagnostics out.

Topics (relative names, so that namespaces and remapping work)
--------------------------------------------------------------
Subscribed, with the sensor-data QoS (best effort, so that best-effort drivers and a reliable
``ros2 bag play`` both connect):

- ``left/image_rect``, ``right/image_rect`` (sensor_msgs/Image), or with
  ``image_transport: compressed`` ``left/image_rect/compressed``,
  ``right/image_rect/compressed`` (sensor_msgs/CompressedImage);
- ``left/camera_info``, ``right/camera_info`` (sensor_msgs/CameraInfo).

Published (reliable), every message with the left image's stamp and frame_id:

- ``depth`` (sensor_msgs/Image 32FC1, metres, NaN unknown), ``points2``
  (sensor_msgs/PointCloud2 of the kept matches), ``disparity`` (stereo_msgs/DisparityImage);
- ``~/matches/image`` (sensor_msgs/Image rgb8), the pair with its matches drawn;
- ``/diagnostics`` (diagnostic_msgs/DiagnosticArray), once per ``diagnostics_period_s``.

Threads
-------
The executor's thread runs the callbacks: they convert the images, pair them and hand the pair
over (:class:`~.handover.Handover`, at most ``max_pending_pairs``; the newest wins). A pair that
comes before any calibration is held for up to ``calibration_wait_s``
(:class:`~.calibration_hold.CalibrationHold`). One worker thread rectifies the pair (with
``rectify``), runs the pipeline and publishes. Shutdown sets a stop event and joins the worker.

Accounting
----------
Every pair received is, at any moment, processed, dropped (displaced by a newer one), failed
(the pipeline or a publisher raised), rejected (by cause: ``image``, ``size``, ``calibration``,
``rectify``), held for a calibration, waiting for the worker, or in progress; the diagnostics
report each count. A callback never lets an exception reach the executor: the node outlives any
message.
"""

from __future__ import annotations

import math
import sys
import threading
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions

from ..pipeline import (
    Calibration,
    CalibrationError,
    PipelineError,
    PipelineParams,
    StereoPipeline,
    parameter_specs,
)
from ..pipeline.warmup import KernelLoader
from ..rectify import CameraModel, RectifyError, StereoRectifier, rectify_enabled
from ..road import RoadEstimator, RoadParams, road_parameter_specs
from ..visualization import draw_matches
from .calibration_hold import CalibrationHold
from .calibration_source import CalibrationResolver, ResolvedCalibration
from .diagnostics import ERROR, OK, TaskReport, to_diagnostic_array
from .errors import CameraInfoError, ConfigurationError, ImageConversionError
from .handover import Handover
from .health import HealthLimits, NodeStats, assess, summary_of
from .image_codec import array_to_image_msg, compressed_msg_to_rgb8, copy_header, to_rgb8
from .node_main import run_node
from .node_params import NodeConfig, descriptor, node_param_specs
from .outputs import build_outputs
from .road_outputs import RoadSummary, build_road_outputs, road_report, road_summary_of
from .stereo_image_proc_params import FOREIGN, foreign_parameters_message
from .sync import LEFT, RIGHT, StereoSync
from .topics import camera_info_topic

__all__ = ['NODE_NAME', 'StereoDepthLifecycleNode', 'StereoDepthNode', 'main', 'main_managed']

NODE_NAME = 'stereo_depth_node'

_SIDES = ('left', 'right')
_SYNC_PARAMS = frozenset({'approximate_sync', 'approximate_sync_tolerance_seconds',
                          'queue_size'})
_CALIBRATION_PARAMS = frozenset({'calibration_source', 'left_camera_info_file',
                                 'right_camera_info_file', 'fx_px', 'fy_px', 'cx_px', 'cy_px',
                                 'baseline_m'})
_WARN_THROTTLE_S = 5.0
_JOIN_TIMEOUT_S = 10.0
_HOLD_CHECK_PERIOD_S = 0.05
#: Pairs held at once for a late calibration (a lost fragment holds the CameraInfos behind it
#: back for some frames; 8 pairs of 640x480 rgb8 are 15 MB).
_HELD_PAIRS = 8
_LISTENERS_CHECK_PERIOD_S = 0.25
#: The kernels load after the first pair is done (so that it does not share the interpreter
#: lock with the load), or after this long without one, s.
_KERNEL_LOAD_WAIT_S = 3.0


class _Pair(NamedTuple):
    """A converted pair that has no calibration yet."""

    left_rgb: NDArray[np.uint8]
    right_rgb: NDArray[np.uint8]
    header: Any
    stamp_ns: int
    receipt_ns: int


class _Job(NamedTuple):
    """A converted pair, with everything the worker needs to process and publish it."""

    left_rgb: NDArray[np.uint8]
    right_rgb: NDArray[np.uint8]
    header: Any
    stamp_ns: int
    calibration: ResolvedCalibration
    params: PipelineParams
    road: RoadParams
    config: NodeConfig
    receipt_ns: int


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _normalized(name: str, value: Any) -> Any:
    """``rectify`` may be given as a boolean (``-p rectify:=true``): make it the string."""
    if name == 'rectify' and isinstance(value, bool):
        return 'true' if value else 'false'
    return value


def _camera_model(info: Any) -> CameraModel:
    """Build the rectifier's camera model of a CameraInfo (RectifyError if it cannot be)."""
    try:
        return CameraModel.from_flat(int(info.width), int(info.height), list(info.k),
                                     list(info.d), list(info.r), list(info.p),
                                     str(info.distortion_model))
    except (TypeError, ValueError) as exc:
        if isinstance(exc, RectifyError):
            raise
        msg = f'camera_info cannot be a camera model: {exc}'
        raise RectifyError(msg) from exc


def _describe(resolved: ResolvedCalibration) -> str:
    c = resolved.calibration
    return (f'from {resolved.source}: fx {c.fx_px:g} px, fy {c.fy_px:g} px, cx {c.cx_px:g} px, '
            f'cy {c.cy_px:g} px, baseline {c.baseline_m:g} m')


class _StereoDepth:
    """The node's work, shared by the plain node and the managed one (a mixin of an rclpy node).

    :class:`StereoDepthNode` and :class:`StereoDepthLifecycleNode` add it to their rclpy base.

    Its life, in the lifecycle's words: :meth:`_init_core` declares the parameters and starts
    the diagnostics; :meth:`_configure_core` reads and checks the parameters, makes the
    publishers, starts the worker thread and warms the kernels; :meth:`_activate_core`
    subscribes (while someone listens); :meth:`_deactivate_core` lets the inputs go, the
    pipeline kept warm; :meth:`_cleanup_core` stops the worker and drops the publishers.
    """

    _managed = False

    def _init_core(self) -> None:
        # What stopping needs, first: a refused parameter may end the start right below.
        self._worker: threading.Thread | None = None
        self._stop = threading.Event()
        self._kernels: KernelLoader | None = None
        self._state = 'unconfigured'
        self._configured = False
        self._node_names = frozenset(spec.name for spec in node_param_specs())
        self._pipeline_names = frozenset(spec.name for spec in parameter_specs())
        self._road_names = frozenset(spec.name for spec in road_parameter_specs())
        self._road_summary: RoadSummary | None = None
        # A managed node takes a bad value and refuses to configure with the reason; the plain
        # node refuses to start.
        self._declare_errors = self._declare_parameters(defer=self._managed)
        self._stats = NodeStats()
        self._listeners_timer: Any = None
        self._hold_timer: Any = None
        from diagnostic_msgs.msg import DiagnosticArray

        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # Diagnostics run on a steady clock: with use_sim_time and a paused bag they still
        # report (stale input), and simulated time does not change their period.
        period = self.get_parameter('diagnostics_period_s').value
        self._diagnostics_timer = self.create_timer(
            float(period) if isinstance(period, (int, float)) and period > 0 else 1.0,
            self._publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

    def _configure_core(self) -> None:
        """Read and check the parameters, make the publishers, start the worker.

        Raises
        ------
        ConfigurationError
            If the parameters do not make a valid configuration (nothing is left started).

        """
        if self._declare_errors:
            raise ConfigurationError('; '.join(self._declare_errors.values()))
        self._config, self._pipeline_params, self._road_params = self._read_parameters()
        self._road_summary = None
        config = self._config
        self._stop = threading.Event()
        self._sync = StereoSync(approximate=config.approximate_sync,
                                tolerance_ns=config.tolerance_ns, queue_size=config.queue_size)
        self._handover: Handover[_Job] = Handover(config.max_pending_pairs)
        self._hold: CalibrationHold[_Pair] = CalibrationHold(
            int(round(config.calibration_wait_s * 1e9)), capacity=_HELD_PAIRS)
        self._calibration = CalibrationResolver()
        self._configure_calibration(config)
        self._image_size: tuple[int, int] | None = None
        self._last_warning_ns: dict[str, int] = {}
        self._decode = compressed_msg_to_rgb8 if config.image_transport == 'compressed' \
            else to_rgb8
        self._prepare_inputs(config)
        try:
            self._rectify = rectify_enabled(config.rectify, self._image_bases[LEFT],
                                            self._image_bases[RIGHT])
        except RectifyError as exc:  # NodeConfig checked the value; kept for safety
            raise ConfigurationError(str(exc)) from exc
        self._advertise(config)
        self._rectifier = StereoRectifier()
        self._models: list[tuple[Any, CameraModel] | None] = [None, None]
        self._stats.set_rectify(self._rectify)
        self._hold_timer = self.create_timer(_HOLD_CHECK_PERIOD_S, self._expire_held,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        # The pipeline answers at once on numpy; the compiled kernels take over when loaded.
        if self._kernels is None:
            self._kernels = KernelLoader(self._pipeline_params,
                                         first_frame_wait_s=_KERNEL_LOAD_WAIT_S)
            self._kernels.start()
        self._worker = threading.Thread(target=self._run_worker, name='stereo_depth_worker')
        self._worker.start()
        self._configured = True
        self._state = 'inactive'
        self.get_logger().info(
            f'configured: {config.image_transport} images on {self._image_topics[LEFT]} and '
            f'{self._image_topics[RIGHT]}, '
            f'{"approximate" if config.approximate_sync else "exact"} sync, method '
            f'{self._pipeline_params.method}, calibration source {config.calibration_source}, '
            f'rectify {"on" if self._rectify else "off"}; kernels: '
            f'{self._kernels.status().describe()}')

    def _activate_core(self) -> None:
        """Take pairs (while an output has a subscriber, or always with always_compute)."""
        self._state = 'active'
        self._subscribed = None  # the first check decides
        self._listeners_timer = self.create_timer(
            _LISTENERS_CHECK_PERIOD_S, self._check_listeners,
            clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._check_listeners()
        self.get_logger().info('ready: active')

    def _deactivate_core(self) -> None:
        """Take no pair and publish nothing; the worker and the warm pipeline stay."""
        self._state = 'inactive'
        if self._listeners_timer is not None:
            self.destroy_timer(self._listeners_timer)
            self._listeners_timer = None
        self._unsubscribe()
        self._subscribed = False
        self._stats.set_idle(False)
        self.get_logger().info('inactive: no pair taken, the pipeline kept warm')

    def _cleanup_core(self) -> None:
        """Stop the worker and drop what configure made; parameters stay."""
        if self._state == 'active':
            self._deactivate_core()
        self.stop_worker()
        if self._hold_timer is not None:
            self.destroy_timer(self._hold_timer)
            self._hold_timer = None
        for name in ('_depth_pub', '_depth_info_pub', '_points_pub', '_disparity_pub',
                     '_matches_pub'):
            pub = getattr(self, name, None)
            if pub is not None:
                self.destroy_publisher(pub)
                setattr(self, name, None)
        for pub in getattr(self, '_road_pubs', {}).values():
            self.destroy_publisher(pub)
        self._road_pubs = {}
        self._configured = False
        self._state = 'unconfigured'

    # Set-up -------------------------------------------------------------------------------

    def _declare_parameters(self, *, defer: bool) -> dict[str, str]:
        """Declare every parameter; return the refused values by name (``defer`` only).

        Without ``defer`` a value the descriptor refuses (a wrong type, out of range) raises
        ConfigurationError. With it, the parameter takes its default and the reason is kept,
        to refuse the configure transition with (a managed node must not die of a bad file).
        """
        from rcl_interfaces.msg import ParameterDescriptor

        declarations = []
        for spec in node_param_specs():
            declarations.append((spec.name, spec.default, descriptor(
                name=spec.name, type_=spec.type, doc=spec.doc, low=spec.low, high=spec.high,
                choices=spec.choices, read_only=spec.read_only)))
        for pspec in (*parameter_specs(), *road_parameter_specs()):
            declarations.append((pspec.name, pspec.default, descriptor(
                name=pspec.name, type_=pspec.type, doc=pspec.doc, low=pspec.low,
                high=pspec.high, choices=pspec.choices)))
        errors: dict[str, str] = {}
        for name, default, desc in declarations:
            if name == 'rectify':
                desc.dynamic_typing = True  # 'true' or true, 'false' or false, 'auto'
            try:
                self.declare_parameter(name, default, desc)
            except (InvalidParameterTypeException, InvalidParameterValueException,
                    ParameterException) as exc:
                msg = f'parameter {name}: {exc}'
                if not defer:
                    raise ConfigurationError(msg) from exc
                errors[name] = msg
                self.declare_parameter(name, default, desc, ignore_override=True)
        del ParameterDescriptor
        return errors

    def _read_parameters(self) -> tuple[NodeConfig, PipelineParams, RoadParams]:
        self._refuse_foreign_parameters()
        try:
            config = NodeConfig.from_mapping(
                {name: _normalized(name, self.get_parameter(name).value)
                 for name in self._node_names})
            params = PipelineParams.from_mapping(
                {name: self.get_parameter(name).value for name in self._pipeline_names})
            road = RoadParams.from_mapping(
                {name: self.get_parameter(name).value for name in self._road_names})
        except ValueError as exc:
            raise ConfigurationError(str(exc)) from exc
        return config, params, road

    def _refuse_foreign_parameters(self) -> None:
        """Refuse stereo_image_proc's parameters that mean nothing here, naming each."""
        from rcl_interfaces.msg import ParameterDescriptor

        given = {}
        for name in FOREIGN:
            # Declared for a moment only to read whether a value was given (public API).
            value = self.declare_parameter(
                name, None, ParameterDescriptor(dynamic_typing=True)).value
            self.undeclare_parameter(name)
            if value is not None:
                given[name] = value
        problem = foreign_parameters_message(given)
        if problem is not None:
            raise ConfigurationError(problem)

    def _prepare_inputs(self, config: NodeConfig) -> None:
        """Resolve the input topics and set up their QoS state (nothing subscribed yet)."""
        if config.image_transport == 'compressed':
            from sensor_msgs.msg import CompressedImage as ImageType
            suffix = '/compressed'
        else:
            from sensor_msgs.msg import Image as ImageType
            suffix = ''
        self._image_type = ImageType
        # As image_transport's camera subscriber: the image topic is resolved first (namespace
        # and remaps), the transport's suffix goes after it, and camera_info is beside it.
        bases = [self.resolve_topic_name(f'{side}/image_rect') for side in _SIDES]
        self._image_bases = tuple(bases)
        self._image_topics = tuple(base + suffix for base in bases)
        self._info_topics = tuple(camera_info_topic(base) for base in bases)
        reliable = config.input_reliability != 'best_effort'
        self._image_subs: list[Any] = [None, None]
        self._info_subs: list[Any] = [None, None]
        self._input_qos = ['', '']
        self._auto_best_effort: set[int] = set()
        self._qos_overridden = False
        self._resubscribe_timer: Any = None
        self._reliable = [reliable, reliable]
        self._overridable = [True, True]
        self._subscribed: bool | None = None  # the first check decides

    def _image_publishers(self) -> tuple[int, int]:
        """Count the publishers the (left, right) image subscriptions matched; -1: none made."""
        return tuple(-1 if sub is None else int(sub.get_publisher_count())  # type: ignore
                     for sub in self._image_subs[:2])

    def _has_listeners(self) -> bool:
        if self._config.always_compute:
            return True
        return any(pub.get_subscription_count() > 0 for pub in (
            self._depth_pub, self._depth_info_pub, self._points_pub, self._disparity_pub,
            self._matches_pub, *self._road_pubs.values()))

    def _check_listeners(self) -> None:
        """Subscribe to the inputs while someone listens to an output; let go when not."""
        wanted = self._has_listeners()
        if wanted == self._subscribed:
            return
        self._subscribed = wanted
        if wanted:
            for side in (LEFT, RIGHT):
                self._subscribe_side(side, reliable=self._reliable[side],
                                     overridable=self._overridable[side])
        else:
            self._unsubscribe()
        self._stats.set_idle(not wanted)
        self.get_logger().info('an output has a subscriber: taking pairs' if wanted else
                               'no subscriber to any output: idle, inputs not subscribed')

    def _unsubscribe(self) -> None:
        for side in (LEFT, RIGHT):
            for sub in (self._image_subs[side], self._info_subs[side]):
                if sub is not None:
                    self.destroy_subscription(sub)
            self._image_subs[side] = self._info_subs[side] = None

    def _input_qos_profile(self, *, reliable: bool) -> QoSProfile:
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=self._config.qos_depth,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.VOLATILE)

    def _subscribe_side(self, side: int, *, reliable: bool, overridable: bool) -> None:
        """Subscribe to one side's image and camera_info (again, when ``overridable`` is off)."""
        from rclpy.event_handler import SubscriptionEventCallbacks
        from sensor_msgs.msg import CameraInfo

        for old in (self._image_subs[side], self._info_subs[side]):
            if old is not None:
                self.destroy_subscription(old)
        self._reliable[side] = reliable
        self._overridable[side] = False  # the qos_overrides parameters are declared now
        # qos_overrides parameters apply to the first subscription; a later one (the auto
        # switch to best effort) is made as asked, since its parameters say the first's.
        overrides = QoSOverridingOptions.with_default_policies() if overridable else None
        subs = []
        for topic, kind, handler in (
                (self._image_topics[side], self._image_type,
                 lambda msg, s=side: self._on_image(s, msg)),
                (self._info_topics[side], CameraInfo,
                 lambda msg, s=side: self._on_camera_info(s, msg))):
            events = SubscriptionEventCallbacks(
                incompatible_qos=lambda info, s=side, t=topic: self._on_incompatible_qos(
                    s, t, info),
                message_lost=lambda info, s=side: self._stats.lost_in_transport(
                    s, int(info.total_count_change)))
            subs.append(self.create_subscription(
                kind, topic, handler, self._input_qos_profile(reliable=reliable),
                event_callbacks=events, qos_overriding_options=overrides))
        self._image_subs[side], self._info_subs[side] = subs
        got = subs[0].qos_profile.reliability
        self._reliable[side] = got == ReliabilityPolicy.RELIABLE
        self._input_qos[side] = ('reliable' if got == ReliabilityPolicy.RELIABLE
                                 else 'best effort')
        if overridable and (got == ReliabilityPolicy.RELIABLE) != reliable:
            self._qos_overridden = True  # the user chose by qos_overrides: no auto switch
        self._stats.set_input_qos(f'left {self._input_qos[LEFT] or "-"}, right '
                                  f'{self._input_qos[RIGHT] or "-"}')

    def _on_incompatible_qos(self, side: int, topic: str, info: Any) -> None:
        """Say that a publisher cannot reach the subscription, or (auto) give way to it."""
        from rclpy.qos import QoSPolicyKind

        policy = info.last_policy_kind
        resolved = topic
        if (policy == QoSPolicyKind.RELIABILITY and self._config.input_reliability == 'auto'
                and not self._qos_overridden and side not in self._auto_best_effort):
            self._auto_best_effort.add(side)
            self.get_logger().warning(
                f'{resolved}: the publisher offers best effort only; subscribing best effort '
                f'(input_reliability auto). Full-size images may be lost in transport: see the '
                f'README, "Images on a stock ROS 2 install"')
            if self._resubscribe_timer is None:
                self._resubscribe_timer = self.create_timer(0.0, self._resubscribe_best_effort)
            return
        name = getattr(policy, 'name', str(policy)).lower()
        reason = (f'{resolved}: a publisher offers QoS incompatible with the subscription '
                  f'({self._input_qos[side]}; last incompatible policy: {name}); no message '
                  f'comes from it')
        if policy == QoSPolicyKind.RELIABILITY:
            reason += ('; set input_reliability:=best_effort, or qos_overrides.'
                       f'{resolved}.subscription.reliability:=best_effort')
        self._stats.set_input_problem(reason)
        self.get_logger().error(reason, throttle_duration_sec=_WARN_THROTTLE_S)

    def _resubscribe_best_effort(self) -> None:
        timer, self._resubscribe_timer = self._resubscribe_timer, None
        if timer is not None:
            timer.cancel()
            self.destroy_timer(timer)
        for side in sorted(self._auto_best_effort):
            if self._input_qos[side] != 'best effort':
                if self._subscribed and self._state == 'active':
                    self._subscribe_side(side, reliable=False, overridable=False)
                else:
                    self._reliable[side] = False  # when it subscribes again

    def _output_publisher(self, kind: Any, topic: str, qos: QoSProfile, *,
                          overridable: bool = True) -> Any:
        """Make the publisher of an output (managed: a lifecycle one, silent unless active)."""
        overrides = QoSOverridingOptions.with_default_policies() if overridable else None
        make = self.create_lifecycle_publisher if self._managed else self.create_publisher
        return make(kind, topic, qos, qos_overriding_options=overrides)

    def _advertise(self, config: NodeConfig) -> None:
        from sensor_msgs.msg import CameraInfo, Image, PointCloud2
        from stereo_msgs.msg import DisparityImage

        out_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=config.output_qos_depth,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
        self._depth_pub = self._output_publisher(Image, 'depth', out_qos)
        self._depth_info_pub = self._output_publisher(CameraInfo, 'depth/camera_info', out_qos)
        self._points_pub = self._output_publisher(PointCloud2, 'points2', out_qos)
        self._disparity_pub = self._output_publisher(DisparityImage, 'disparity', out_qos)
        self._matches_pub = self._output_publisher(Image, '~/matches/image', out_qos,
                                                   overridable=False)
        self._road_pubs: dict[str, Any] = {}
        if config.publish_road:
            from geometry_msgs.msg import PoseStamped
            from nav_msgs.msg import OccupancyGrid
            from visualization_msgs.msg import MarkerArray

            for name, kind in (('pose', PoseStamped), ('grid', OccupancyGrid),
                               ('obstacles', PointCloud2), ('markers', MarkerArray)):
                self._road_pubs[name] = self._output_publisher(kind, f'road/{name}', out_qos)

    def _configure_calibration(self, config: NodeConfig) -> None:
        try:
            files = CalibrationResolver.load_files(config.left_camera_info_file,
                                                   config.right_camera_info_file)
            error = None
        except CameraInfoError as exc:
            files, error = None, str(exc)
            self.get_logger().error(f'camera_info files: {exc}')
        self._calibration.configure(config, files, error)

    # Parameters ---------------------------------------------------------------------------

    def _split(self, parameters: list[Parameter]) -> tuple[dict[str, Any], dict[str, Any],
                                                           dict[str, Any]]:
        node_changes = {p.name: _normalized(p.name, p.value) for p in parameters
                        if p.name in self._node_names}
        pipeline_changes = {p.name: p.value for p in parameters if p.name in self._pipeline_names}
        road_changes = {p.name: p.value for p in parameters if p.name in self._road_names}
        return node_changes, pipeline_changes, road_changes

    def _validate_parameters(self, parameters: list[Parameter]) -> Any:
        """Refuse a change that makes an invalid configuration, saying why; change nothing."""
        from rcl_interfaces.msg import SetParametersResult

        node_changes, pipeline_changes, road_changes = self._split(parameters)
        if not self._configured:
            # Before configure (managed node): ROS checks type and range now; configure checks
            # the whole. A value set now replaces one the parameters file gave wrong.
            for name in (*node_changes, *pipeline_changes, *road_changes):
                self._declare_errors.pop(name, None)
            return SetParametersResult(successful=True)
        try:
            config = self._config.with_changes(**node_changes)
            self._pipeline_params.with_changes(**pipeline_changes)
            self._road_params.with_changes(**road_changes)
            if 'publish_road' in node_changes:
                msg = 'publish_road is read at configure (start); it cannot change while running'
                raise ValueError(msg)
            if {'left_camera_info_file', 'right_camera_info_file'} & set(node_changes):
                CalibrationResolver.load_files(config.left_camera_info_file,
                                               config.right_camera_info_file)
        except ValueError as exc:
            self.get_logger().warning(f'parameter change refused: {exc}')
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: list[Parameter]) -> None:
        """Apply an accepted change: the next pair uses the new values."""
        node_changes, pipeline_changes, road_changes = self._split(parameters)
        if not (node_changes or pipeline_changes or road_changes) or not self._configured:
            return
        self._config = config = self._config.with_changes(**node_changes)
        self._pipeline_params = self._pipeline_params.with_changes(**pipeline_changes)
        self._road_params = self._road_params.with_changes(**road_changes)
        if _SYNC_PARAMS & set(node_changes):
            self._sync.configure(approximate=config.approximate_sync,
                                 tolerance_ns=config.tolerance_ns, queue_size=config.queue_size)
        if 'max_pending_pairs' in node_changes:
            self._handover.set_max_pending(config.max_pending_pairs)
        if 'calibration_wait_s' in node_changes:
            self._hold.set_wait(int(round(config.calibration_wait_s * 1e9)))
        if _CALIBRATION_PARAMS & set(node_changes):
            self._configure_calibration(config)
            self._retry_held()
        changes = ', '.join(f'{k}={v!r}' for k, v in {**node_changes, **pipeline_changes,
                                                      **road_changes}.items())
        self.get_logger().info(f'parameters changed: {changes}')

    # Callbacks (executor thread) ----------------------------------------------------------

    def _on_image(self, side: int, msg: Any) -> None:
        receipt_ns = self._stats.now_ns()
        (self._stats.left if side == LEFT else self._stats.right).tick(receipt_ns)
        try:
            stamp_ns = _stamp_ns(msg.header.stamp)
            (self._stats.left_stamps if side == LEFT else self._stats.right_stamps).add(stamp_ns)
            add = self._sync.add_left if side == LEFT else self._sync.add_right
            pair = add(stamp_ns, (msg, receipt_ns))
            if pair is not None:
                self._on_pair(pair.left, pair.right, pair.left_stamp_ns)
        except Exception as exc:  # no message may take the executor down; counted and named
            self._reject('image', f'{_SIDES[side]} image could not be handled: '
                                  f'{type(exc).__name__}: {exc}')

    def _on_camera_info(self, side: int, msg: Any) -> None:
        self._calibration.set_camera_info(side, msg)
        if self._hold.item is not None:
            try:
                self._retry_held()
            except Exception as exc:  # a bad CameraInfo must not take the executor down
                self._reject('calibration', f'{_SIDES[side]} camera_info could not be used: '
                                            f'{type(exc).__name__}: {exc}')

    def _reject(self, cause: str, reason: str) -> None:
        self._stats.reject(cause, reason)
        # Throttled per cause, so that one cause does not hide another.
        now_ns = self._stats.now_ns()
        last_ns = self._last_warning_ns.get(cause)
        if last_ns is None or now_ns - last_ns >= _WARN_THROTTLE_S * 1e9:
            self._last_warning_ns[cause] = now_ns
            self.get_logger().warning(f'stereo pair skipped: {reason}')

    def _on_pair(self, left: tuple[Any, int], right: tuple[Any, int], stamp_ns: int) -> None:
        self._stats.pairs.tick()
        (left_msg, left_rx), (right_msg, right_rx) = left, right
        images = []
        for side, msg in ((LEFT, left_msg), (RIGHT, right_msg)):
            try:
                images.append(self._decode(msg))
            except ImageConversionError as exc:
                self._reject('image', f'{_SIDES[side]} image: {exc}')
                return
        left_rgb, right_rgb = images
        if left_rgb.shape != right_rgb.shape:
            self._reject('size', f'left and right images differ in size: '
                                 f'{left_rgb.shape[1]}x{left_rgb.shape[0]} and '
                                 f'{right_rgb.shape[1]}x{right_rgb.shape[0]}')
            return
        self._image_size = (int(left_rgb.shape[1]), int(left_rgb.shape[0]))
        pair = _Pair(left_rgb=left_rgb, right_rgb=right_rgb, header=copy_header(left_msg.header),
                     stamp_ns=stamp_ns, receipt_ns=max(left_rx, right_rx))
        # The pairs held for a calibration go first; when this one goes on, those still held
        # are refused (no pair is processed after a newer one); when it cannot, it waits behind.
        self._retry_held()
        error = self._dispatch(pair)
        if error is None:
            for refused in self._hold.refuse_all():
                self._refuse_held(refused)
        else:
            self._refuse_held(self._hold.hold(pair, error, self._stats.now_ns()))

    def _dispatch(self, pair: _Pair) -> str | None:
        """Hand ``pair`` to the worker with its calibration; return why not, if there is none."""
        image_size = (int(pair.left_rgb.shape[1]), int(pair.left_rgb.shape[0]))
        try:
            resolved = self._calibration.resolve(image_size, pair.stamp_ns,
                                                 self._config.camera_info_tolerance_ns)
        except CameraInfoError as exc:
            self._stats.set_calibration('', str(exc))
            return str(exc)
        self._stats.set_calibration(_describe(resolved))
        self._handover.put(_Job(
            left_rgb=pair.left_rgb, right_rgb=pair.right_rgb, header=pair.header,
            stamp_ns=pair.stamp_ns, calibration=resolved, params=self._pipeline_params,
            road=self._road_params, config=self._config, receipt_ns=pair.receipt_ns))
        return None

    def _retry_held(self) -> None:
        """Hand the held pairs over, oldest first, whose calibration is there now."""
        for pair in self._hold.items:
            error = self._dispatch(pair)
            if error is None:
                for refused in self._hold.release(pair):  # older ones: refused
                    self._refuse_held(refused)
            else:
                self._hold.explain(pair, error)

    def _refuse_held(self, refused: tuple[_Pair, str] | None) -> None:
        if refused is not None:
            wait_s = self._hold.wait_ns / 1e9
            waited = f' (held {wait_s:g} s for a calibration)' if wait_s > 0 else ''
            self._reject('calibration', f'{refused[1]}{waited}')

    def _expire_held(self) -> None:
        for refused in self._hold.expire(self._stats.now_ns()):
            self._refuse_held(refused)

    def _state_report(self) -> TaskReport:
        report = TaskReport('state')
        text = {'active': 'active',
                'inactive': 'inactive: no pair taken (managed node: activate it)',
                'unconfigured': 'unconfigured (managed node: configure, then activate it)',
                'finalized': 'finalized'}.get(self._state, self._state)
        if self._declare_errors:
            report.merge_summary(ERROR, 'parameters refused: ' + '; '.join(
                self._declare_errors.values()))
        report.merge_summary(OK, text)
        report.add('Lifecycle state', self._state)
        report.add('Managed', 'yes' if self._managed else 'no')
        return report

    def _publish_diagnostics(self) -> None:
        if not self._configured:
            hardware_id = self.get_parameter('hardware_id').value
            self._diagnostics_pub.publish(to_diagnostic_array(
                [self._state_report()], node_name=self.get_name(),
                hardware_id=str(hardware_id), stamp=self.get_clock().now().to_msg()))
            return
        config = self._config
        # Whether a calibration is there now, for the size of the last pair (unchecked before
        # the first pair).
        try:
            self._stats.set_calibration(_describe(self._calibration.resolve(self._image_size)))
        except CameraInfoError as exc:
            self._stats.set_calibration('', str(exc))
        hold = self._hold.counters()
        sync_mode = (f'approximate, tolerance {config.approximate_sync_tolerance_seconds:g} s'
                     if config.approximate_sync else 'exact')
        snapshot = self._stats.snapshot(
            handover=self._handover.counters(), sync=self._sync.counters, sync_mode=sync_mode,
            sync_waiting=self._sync.waiting(), held=hold.holding, held_released=hold.released,
            rectify_builds=(self._rectifier.left.build_count,
                            self._rectifier.right.build_count),
            kernels=self._kernels.status().describe() if self._kernels is not None else '',
            image_publishers=self._image_publishers())
        limits = HealthLimits(
            expected_rate_hz=config.expected_rate_hz, rate_tolerance=config.rate_tolerance,
            stale_timeout_s=config.stale_timeout_s,
            min_uniformity_percent=config.min_uniformity_percent,
            min_matches=config.min_matches, max_stamp_age_s=config.max_stamp_age_s)
        reports = [*assess(snapshot, limits), self._state_report()]
        if self._road_params.road:
            reports.append(road_report(self._road_summary))
        array = to_diagnostic_array(reports,
                                    node_name=self.get_name(), hardware_id=config.hardware_id,
                                    stamp=self.get_clock().now().to_msg())
        self._diagnostics_pub.publish(array)

    # Worker thread ------------------------------------------------------------------------

    def _swap_in_kernels(self) -> None:
        """Use the compiled kernels from the next pair on, once they are loaded (worker)."""
        if self._kernels.swap_in():
            self.get_logger().info(f'compiled kernels in use: {self._kernels.status().describe()}'
                                   f'; {self._stats.processed_count()} pairs ran on numpy before')

    def _run_worker(self) -> None:
        pipeline: StereoPipeline | None = None
        pipeline_params: PipelineParams | None = None
        road: RoadEstimator | None = None
        while not self._stop.is_set():
            self._swap_in_kernels()
            job = self._handover.get(timeout_s=0.1)
            if job is None:
                continue
            self._stats.begin_job()
            try:
                if self._rectify:
                    job = self._rectified(job)
                    if job is None:
                        continue
                if pipeline is None or job.params != pipeline_params:
                    pipeline, pipeline_params = StereoPipeline(job.params), job.params
                if not job.road.road:
                    road = None
                elif road is None or road.params != job.road:
                    road = RoadEstimator(job.road)  # a new smoothing from this pair on
                self._process(pipeline, road, job)
            except PipelineError as exc:
                self._stats.failed(f'pipeline: {exc}')
                self.get_logger().warning(f'stereo pair failed: {exc}',
                                          throttle_duration_sec=_WARN_THROTTLE_S)
            except Exception as exc:  # the node must outlive any one pair
                if self._stop.is_set() or not self.context.ok():
                    break
                self._stats.failed(f'{type(exc).__name__}: {exc}')
                self.get_logger().error(f'stereo pair failed: {type(exc).__name__}: {exc}',
                                        throttle_duration_sec=_WARN_THROTTLE_S)
            finally:
                self._stats.end_job()
                self._kernels.frame_done()

    def _model(self, side: int, info: Any) -> CameraModel:
        """Return the camera model of ``info``, built once per CameraInfo (worker thread)."""
        cached = self._models[side]
        if cached is not None and cached[0] is info:
            return cached[1]
        model = _camera_model(info)
        self._models[side] = (info, model)
        return model

    def _rectified(self, job: _Job) -> _Job | None:
        """Rectify the pair of ``job``; ``None`` (rejected, counted) when it cannot be."""
        try:
            infos = job.calibration.infos
            if infos is None:
                msg = (f'rectify needs the camera models of CameraInfo or camera_info files, but '
                       f'the calibration comes from {job.calibration.source}')
                raise RectifyError(msg)
            left, right, g = self._rectifier.rectify_pair(
                job.left_rgb, job.right_rgb, self._model(LEFT, infos[0]),
                self._model(RIGHT, infos[1]))
            calibration = Calibration(fx_px=g.fx_px, fy_px=g.fy_px, cx_px=g.cx_px,
                                      cy_px=g.cy_px, baseline_m=g.baseline_m,
                                      cx_right_px=g.cx_right_px)
        except (RectifyError, CalibrationError) as exc:
            reason = f'rectify: {exc}'
            self._stats.set_rectify(True, str(exc))
            self._stats.reject('rectify', reason)
            self.get_logger().warning(f'stereo pair skipped: {reason}',
                                      throttle_duration_sec=_WARN_THROTTLE_S)
            return None
        self._stats.set_rectify(True, '')
        return job._replace(left_rgb=np.ascontiguousarray(left),
                            right_rgb=np.ascontiguousarray(right),
                            calibration=job.calibration._replace(calibration=calibration))

    def _process(self, pipeline: StereoPipeline, road: RoadEstimator | None, job: _Job) -> None:
        calibration = job.calibration.calibration
        result = pipeline.process(job.left_rgb, job.right_rgb, calibration)
        # The road stage on this pair's depth, in the worker: its smoothing needs the pairs
        # in order.
        road_result = (road.update(result.depth_m, calibration, stamp_ns=job.stamp_ns,
                                   images=(job.left_rgb, job.right_rgb),
                                   matches=(result.matches.left_xy, result.matches.depth_m))
                       if road is not None else None)
        outputs = build_outputs(result, job.left_rgb, calibration, job.header, job.params)
        config = job.config
        # Deactivated while it ran (managed node): processed, but nothing is published.
        active = self._state == 'active'
        if active and config.publish_depth:
            self._depth_pub.publish(outputs.depth)
            self._depth_info_pub.publish(outputs.depth_info)
        if active and config.publish_points:
            self._points_pub.publish(outputs.points2)
        if active and config.publish_disparity:
            self._disparity_pub.publish(outputs.disparity)
        if road_result is not None:
            self._road_summary = road_summary_of(road_result)
            if active and self._road_pubs:
                messages = build_road_outputs(road_result, job.header,
                                              road_frame=config.road_frame)
                for name, message in messages._asdict().items():
                    if message is not None and name in self._road_pubs:
                        self._road_pubs[name].publish(message)
        latency_ms = (self._stats.now_ns() - job.receipt_ns) / 1e6
        now_ns = self.get_clock().now().nanoseconds
        stamp_age_s = (now_ns - job.stamp_ns) / 1e9 if now_ns > 0 else math.nan
        self._stats.processed(summary_of(result), result.timings_ms, latency_ms, stamp_age_s)
        if active and (config.matches_image == 'always' or (
                config.matches_image == 'auto' and self._matches_pub.get_subscription_count())):
            picture = draw_matches(job.left_rgb, job.right_rgb, result.matches)
            self._matches_pub.publish(array_to_image_msg(picture, 'rgb8', job.header))

    # Shutdown -----------------------------------------------------------------------------

    def stop_worker(self) -> None:
        """Stop the worker thread and wait for it; pairs still waiting are dropped (counted)."""
        if self._stop.is_set() or self._worker is None:
            return
        self._stop.set()
        self._handover.close()
        for refused in self._hold.refuse_all():
            self._refuse_held(refused)
        if self._worker.is_alive() and self._worker is not threading.current_thread():
            self._worker.join(timeout=_JOIN_TIMEOUT_S)
            if self._worker.is_alive():
                self.get_logger().error(f'worker thread did not stop within {_JOIN_TIMEOUT_S} s')
                return
        self._worker = None
        s = self._stats.snapshot(handover=self._handover.counters(), sync=self._sync.counters,
                                 sync_mode='')
        self.get_logger().info(
            f'worker stopped and joined: pairs received {s.pairs_received}, processed '
            f'{s.processed}, dropped {s.dropped}, failed {s.failed}, rejected '
            f'{s.rejected_total}')

    def destroy_node(self) -> None:
        """Stop the worker and the kernels' loading, then destroy the node."""
        self.stop_worker()
        if self._kernels is not None:
            self._kernels.stop()
        self._state = 'finalized'
        super().destroy_node()  # type: ignore[misc]


class StereoDepthNode(_StereoDepth, Node):
    """The stereo depth node (see the module docstring for topics and threads).

    It configures and activates itself as it starts.

    Parameters
    ----------
    node_name : str
        Name of the node.
    **kwargs
        Passed to :class:`rclpy.node.Node` (``namespace``, ``parameter_overrides``, ...).

    Raises
    ------
    ConfigurationError
        If the parameters given at start-up (a params file, ``-p``) are of the wrong type, out
        of range, or do not make a valid configuration together.

    """

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        Node.__init__(self, node_name, **kwargs)
        try:
            self._init_core()
            self._configure_core()
        except ConfigurationError:
            self.destroy_node()
            raise
        self._activate_core()


class StereoDepthLifecycleNode(_StereoDepth, LifecycleNode):
    """The stereo depth node as a managed (lifecycle) node, for a lifecycle manager.

    Transitions (``ros2 lifecycle set <node> <transition>``):

    - configure: read and check the parameters (a refused value of the parameters file, or
      values that do not make a valid configuration, fail the transition with the reason in
      the log and the ``state`` diagnostic); make the publishers; start the worker and warm
      the kernels (the pipeline answers on numpy until they are loaded);
    - activate: subscribe to the inputs (while someone listens to an output) and publish;
    - deactivate: let the inputs go, publish nothing; the worker and the pipeline stay warm;
    - cleanup: stop the worker and drop the publishers; configure can follow again;
    - shutdown: as cleanup, from any state.

    The diagnostics are published in every state and say which.
    """

    _managed = True

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        LifecycleNode.__init__(self, node_name, **kwargs)
        self._init_core()
        if self._declare_errors:
            for reason in self._declare_errors.values():
                self.get_logger().error(f'{reason}; configure will be refused until it is set')
        self.get_logger().info('unconfigured: configure, then activate (ros2 lifecycle set)')

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Read and check the parameters, make the publishers, start the worker."""
        try:
            self._configure_core()
        except ConfigurationError as exc:
            self._configured = False
            self.stop_worker()
            self.get_logger().error(f'configure refused: {exc}')
            self._state = 'unconfigured'
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Activate the publishers, then take pairs."""
        result = super().on_activate(state)
        self._activate_core()
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Take no pair, then silence the publishers."""
        self._deactivate_core()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop the worker and drop the publishers."""
        self._cleanup_core()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop everything, from any state."""
        self._cleanup_core()
        self._state = 'finalized'
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop everything after an error in a transition; back to unconfigured."""
        self._cleanup_core()
        return TransitionCallbackReturn.SUCCESS


def main(args: list[str] | None = None) -> int:
    """Run the node until Ctrl-C or SIGTERM; return the exit code (2 for a bad configuration)."""
    return run_node(StereoDepthNode, name=NODE_NAME, args=args,
                    start_errors=(ConfigurationError,))


def main_managed(args: list[str] | None = None) -> int:
    """Run the managed node until Ctrl-C or SIGTERM (a bad configuration fails configure)."""
    return run_node(StereoDepthLifecycleNode, name=NODE_NAME, args=args,
                    start_errors=(ConfigurationError,))


if __name__ == '__main__':
    sys.exit(main())
