"""Getting the compiled kernels ready: before the first frame, or behind the running pipeline.

A process's first call of each compiled kernel loads it from numba's disk cache (a fraction of a
second in all), or compiles it when the cache is empty or stale: a first run on a machine, a new
install (the cache sits beside the installed files), a new numba or a new CPU. That compile took
8 s on an Intel Xeon and 21 s on an AMD EPYC of this project's 2-core VMs.

Two ways to pay it:

- :func:`warm_up` runs the pipeline once on a small generated pair and returns when every kernel
  is loaded (or compiled and cached). Tools that process a file or a suite call it first and
  report its time on its own (``warmup_ms``), so that no stage time includes it.
- :class:`KernelLoader` is for a process that must answer at once (the ROS node): it defers the
  kernels (:func:`.kernels.defer`: the pipeline runs on its numpy references, same results,
  about 2.5 times slower), compiles them in a child process, so that the compiler does not hold
  this process's interpreter lock, loads them here on a background thread from the cache the
  child filled, and then hands them over (:meth:`KernelLoader.swap_in`) between two frames.
  Measured on the AMD EPYC VM with a cold cache: the first depth came 1.3 s after start,
  the compiled kernels took over after 24 s, and a 10 Hz replay lost no pair meanwhile (the
  README's "Compiled kernels" has the comparison with compiling at install time).

``python -m farm_stereo_depth.pipeline.warmup`` is that child: it compiles (or loads) the kernels
of every method and exits; run by hand it fills the cache ahead of time.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass
import math
import os
import subprocess
import sys
import threading
import time

import cv2
import numpy as np

from . import kernels
from .calibration import Calibration
from .kernels.cache_mark import marked, write_mark
from .params import PipelineParams
from .run import StereoPipeline

__all__ = ['LOADING', 'WARMUP_METHODS', 'KernelLoader', 'LoaderStatus', 'main', 'warm_up']

#: How :meth:`LoaderStatus.describe` begins while the kernels load (a node's diagnostics).
LOADING = 'numpy while the compiled kernels load'

_SIZE_PX = (160, 120)
_SHIFT_PX = 12
#: Methods whose runs load every compiled kernel (sift and sgbm use a subset of them).
WARMUP_METHODS = ('improved', 'paper')
_CHILD_TIMEOUT_S = 600.0
#: The compile process gives way to the pipeline it runs behind (which serves pairs meanwhile).
_CHILD_NICENESS = 10


def _pair() -> tuple[np.ndarray, np.ndarray, Calibration]:
    width, height = _SIZE_PX
    rng = np.random.default_rng(0)
    texture = cv2.resize(rng.random((height // 4, (width + _SHIFT_PX) // 4, 3)).astype(
        np.float32), (width + _SHIFT_PX, height), interpolation=cv2.INTER_CUBIC)
    texture = np.clip(texture * 255.0, 0, 255).astype(np.uint8)
    # The right camera sees the texture shifted left: a disparity of _SHIFT_PX everywhere.
    left = np.ascontiguousarray(texture[:, :width])
    right = np.ascontiguousarray(texture[:, _SHIFT_PX:])
    calibration = Calibration(fx_px=200.0, fy_px=200.0, cx_px=width / 2, cy_px=height / 2,
                              baseline_m=0.1)
    return left, right, calibration


def _road_depth() -> tuple[np.ndarray, Calibration]:
    """Make a small depth map of a level road 1.3 m below the camera, a box standing on it."""
    width, height = 320, 240
    calibration = Calibration(fx_px=300.0, fy_px=300.0, cx_px=width / 2, cy_px=height / 2,
                              baseline_m=0.1)
    rows = np.arange(height, dtype=np.float32)[:, None] - np.float32(calibration.cy_px)
    with np.errstate(divide='ignore'):
        road = np.where(rows > 0, np.float32(calibration.fy_px * 1.3) / rows, np.nan)
    depth = np.broadcast_to(road, (height, width)).astype(np.float32)
    box_m, top_m = 6.0, 1.0  # 6 m ahead, 1 m tall, 1 m wide, on the road
    v_foot = calibration.cy_px + calibration.fy_px * 1.3 / box_m
    v_top = calibration.cy_px + calibration.fy_px * (1.3 - top_m) / box_m
    u_half = calibration.fx_px * 0.5 / box_m
    box = np.s_[int(v_top):int(v_foot), int(width / 2 - u_half):int(width / 2 + u_half)]
    depth[box] = box_m
    return depth, calibration


def warm_up(params: PipelineParams | None = None) -> float:
    """Run the pipeline and the road stage once on small inputs; return the seconds it took.

    Every kernel the method and the road stage use is then loaded (or compiled and cached), also
    while the kernels are deferred (the run is :func:`.kernels.forced` in the calling thread).
    Without the compiled kernels there is nothing to load and this returns at once.
    """
    if not kernels.available():
        return 0.0
    from ..road import RoadEstimator  # the road stage builds on the pipeline's modules

    start = time.perf_counter()
    left, right, calibration = _pair()
    base = params if params is not None else PipelineParams()
    with kernels.forced(), StereoPipeline(base, threads=1) as pipeline:
        pipeline.process(left, right, calibration)
    road_depth, road_calibration = _road_depth()
    with kernels.forced():  # with images, as the node runs it: its checks use kernels too
        RoadEstimator().update(road_depth, road_calibration,
                               images=_road_images(road_depth, road_calibration))
    return time.perf_counter() - start


def _road_images(depth_m: np.ndarray, calibration: Calibration) -> tuple[np.ndarray, np.ndarray]:
    """Make a textured pair that shows ``depth_m`` (its box passes the road stage's checks)."""
    import cv2

    noise = np.random.default_rng(0).integers(0, 256, depth_m.shape, dtype=np.uint8)
    left = np.asarray(cv2.GaussianBlur(noise, (5, 5), 1.0), np.uint8)
    with np.errstate(divide='ignore', invalid='ignore'):
        disparity = np.nan_to_num(calibration.focal_baseline_px_m / depth_m, nan=0.0)
    rows, columns = np.indices(depth_m.shape, dtype=np.float32)
    map_x = np.asarray(columns + disparity, np.float32)
    right = np.asarray(cv2.remap(left, map_x, np.asarray(rows, np.float32), cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_REFLECT_101), np.uint8)
    return left, right


def warm_up_methods(methods: Sequence[str] = WARMUP_METHODS,
                    params: PipelineParams | None = None,
                    stop: threading.Event | None = None) -> float:
    """Warm up ``params`` (if given) and each method's defaults; return the seconds in all.

    A set ``stop`` event ends it between two warm-ups.
    """
    start = time.perf_counter()
    for each in ([params] if params is not None else []) + [
            PipelineParams.for_method(method) for method in methods]:
        if stop is not None and stop.is_set():
            return time.perf_counter() - start
        warm_up(each)
    if kernels.available() and set(WARMUP_METHODS) <= set(methods):
        write_mark()  # the next process of this environment loads them without a child
    return time.perf_counter() - start


@dataclass(frozen=True)
class LoaderStatus:
    """Where a :class:`KernelLoader` is.

    Attributes
    ----------
    state : str
        ``'off'`` (no compiled kernels in this process: numpy only), ``'loading'``, ``'ready'``
        (loaded, waiting for :meth:`KernelLoader.swap_in`), ``'in use'``, or ``'failed'``
        (numpy only; ``error`` says why).
    compile_s : float
        Wall time of the child process that compiled (or found cached) the kernels, s (NaN
        before it ended, or when there was none).
    load_s : float
        Time to load them in this process afterwards, s (NaN before).
    elapsed_s : float
        Seconds since :meth:`KernelLoader.start` until the kernels were ready (or until now).
    error : str
        Why the kernels are not used, when ``state`` is ``'failed'`` or ``'off'``.

    """

    state: str
    compile_s: float
    load_s: float
    elapsed_s: float
    error: str = ''

    def describe(self) -> str:
        """One line for a log or a diagnostic value."""
        if self.state == 'off':
            return f'numpy ({kernels.jit_status()})'
        if self.state == 'loading':
            return f'{LOADING} ({self.elapsed_s:.0f} s so far)'
        if self.state == 'failed':
            return f'numpy (the compiled kernels failed to load: {self.error})'
        if math.isnan(self.compile_s):
            how = f'loaded from the cache in {self.load_s:.1f} s'
        else:
            how = (f'compiled in a child process in {self.compile_s:.1f} s, then loaded in '
                   f'{self.load_s:.1f} s')
        return f'{kernels.jit_status()} ({how}, {self.elapsed_s:.1f} s after start)'


class KernelLoader:
    """Compile the kernels in a child process and load them here, behind a running pipeline.

    :meth:`start` defers the kernels for the whole process (numpy until :meth:`swap_in`) and
    starts a background thread, which runs ``python -m farm_stereo_depth.pipeline.warmup`` as a
    child process (its own session, so that a Ctrl-C meant for this process does not reach it),
    then warms up ``params`` and every method in this process, which now loads the kernels
    from the cache the child filled. When an earlier warm-up left its mark for this very
    environment (:mod:`.kernels.cache_mark`), the cache is warm and there is no child: the
    kernels load here at once (0.2-1.5 s). The owner calls :meth:`swap_in` between two frames; it
    resumes the kernels once they are loaded. :meth:`stop` ends the child and the thread.

    Loading in this process holds the interpreter lock for most of its second, so it waits
    until the owner's first frame is done (:meth:`frame_done`), or ``first_frame_wait_s`` has
    passed without one: a node's first depth then costs what one numpy frame costs, instead of
    sharing the lock with the load (on the AMD EPYC VM the first depth came 1.1 s after the
    node was ready with the load beside it).

    Parameters
    ----------
    params : PipelineParams, optional
        The parameters the owner runs with, warmed up beside every method's defaults.
    child : bool
        Compile in a child process first (True); False compiles on the background thread of
        this process, which then holds the interpreter lock for much of the compile.
    first_frame_wait_s : float
        Longest wait for the first frame before loading, s (0: load at once).

    """

    def __init__(self, params: PipelineParams | None = None, *, child: bool = True,
                 first_frame_wait_s: float = 0.0) -> None:
        self._params = params
        self._child_enabled = child
        self._first_frame_wait_s = max(0.0, float(first_frame_wait_s))
        self._first_frame = threading.Event()
        self._lock = threading.Lock()
        self._child: subprocess.Popen[bytes] | None = None
        self._stopping = threading.Event()
        self._loaded = threading.Event()
        self._thread: threading.Thread | None = None
        self._start = time.monotonic()
        self._ready_at: float | None = None
        self._compile_s = float('nan')
        self._load_s = float('nan')
        self._error = ''
        self._in_use = False

    def start(self) -> None:
        """Defer the kernels and start loading them in the background (once)."""
        if self._thread is not None or not kernels.available():
            return
        kernels.defer()
        self._start = time.monotonic()
        self._thread = threading.Thread(target=self._run, name='kernel_loader', daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            if self._child_enabled and not marked():
                self._compile_in_child()
            self._first_frame.wait(self._first_frame_wait_s)  # stop() sets it too
            if self._stopping.is_set():
                return
            self._load_s = warm_up_methods(params=self._params, stop=self._stopping)
            if self._stopping.is_set():
                return
            self._ready_at = time.monotonic()
            self._loaded.set()
        except Exception as exc:  # the process goes on, on numpy; the status says why
            self._error = f'{type(exc).__name__}: {exc}'

    def _compile_in_child(self) -> None:
        start = time.monotonic()
        with self._lock:
            if self._stopping.is_set():
                return
            self._child = subprocess.Popen(
                [sys.executable, '-m', 'farm_stereo_depth.pipeline.warmup', '--nice',
                 str(_CHILD_NICENESS)],
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                start_new_session=True, env=dict(os.environ))
        try:
            _, stderr = self._child.communicate(timeout=_CHILD_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self._child.kill()
            self._child.communicate()
            msg = f'the compile process did not end within {_CHILD_TIMEOUT_S:g} s'
            raise RuntimeError(msg) from None
        self._compile_s = time.monotonic() - start
        if self._child.returncode != 0 and not self._stopping.is_set():
            # Compiling here instead still works; say why the child did not.
            lines = stderr.decode(errors='replace').strip().splitlines()
            self._error = (f'compile process exited {self._child.returncode}: '
                           f'{lines[-1] if lines else "no message"}')

    def frame_done(self) -> None:
        """Tell the loader that a frame was done (any thread; cheap): it may load now."""
        self._first_frame.set()

    def swap_in(self) -> bool:
        """Resume the compiled kernels if they are loaded; True the one time that happens.

        Call it from the thread that runs the pipeline, between two frames.
        """
        if self._in_use or not self._loaded.is_set():
            return False
        kernels.resume()
        self._in_use = True
        return True

    def wait(self, timeout_s: float | None = None) -> bool:
        """Wait until the kernels are loaded (or loading failed); True when they are loaded."""
        if self._thread is None:
            return False
        self._thread.join(timeout_s)
        return self._loaded.is_set()

    def status(self) -> LoaderStatus:
        """Where the loader is now."""
        if not kernels.available():
            return LoaderStatus('off', float('nan'), float('nan'), 0.0,
                                kernels.jit_status())
        end = self._ready_at if self._ready_at is not None else time.monotonic()
        elapsed = end - self._start
        if self._in_use:
            state = 'in use'
        elif self._loaded.is_set():
            state = 'ready'
        elif self._thread is not None and not self._thread.is_alive():
            state = 'failed'
        else:
            state = 'loading'
        return LoaderStatus(state, self._compile_s, self._load_s, elapsed, self._error)

    def stop(self, timeout_s: float = 2.0) -> None:
        """End the child process (if it still runs) and the background thread.

        The kernels are no longer deferred afterwards: another pipeline of this process that
        runs later compiles or loads them on its first frame, as without a loader.
        """
        self._stopping.set()
        self._first_frame.set()  # a loader waiting for the first frame waits no more
        with self._lock:
            child = self._child
        if child is not None and child.poll() is None:
            child.terminate()
            try:
                child.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                child.kill()
        if self._thread is not None:
            # An in-process load cannot be interrupted; it is short, and the thread is a daemon.
            self._thread.join(timeout_s)
            if not self._in_use:
                kernels.resume()


def main(argv: Sequence[str] | None = None) -> int:
    """Compile (or load) the kernels of every method; print the seconds it took."""
    parser = argparse.ArgumentParser(
        prog='python -m farm_stereo_depth.pipeline.warmup',
        description="Compile the pipeline's kernels into numba's disk cache (or load them).")
    parser.add_argument('--nice', type=int, default=0, metavar='N',
                        help="lower this process's priority by N first (0..19)")
    args = parser.parse_args(argv)
    if args.nice > 0:
        os.nice(min(args.nice, 19))
    seconds = warm_up_methods()
    print(f'kernels {kernels.jit_status()}: ready in {seconds:.1f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
