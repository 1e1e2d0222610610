"""Kernels made at their first call, whatever the order their modules are imported in."""

import subprocess
import sys

import pytest

from farm_stereo_depth.pipeline import kernels

needs_kernels = pytest.mark.skipif(not kernels.enabled(), reason='compiled kernels are off')

# The pipeline's kernels are made by a first pair; the road stage's module is imported only
# then, and its kernels must still be made at their first call (here: by the warm-up).
_LATE_IMPORT = """
from farm_stereo_depth.pipeline.warmup import _pair, _road_depth
from farm_stereo_depth.pipeline import StereoPipeline, PipelineParams
left, right, calibration = _pair()
with StereoPipeline(PipelineParams(), threads=1) as pipeline:
    pipeline.process(left, right, calibration)
import farm_stereo_depth.road.kernels as road_kernels
from farm_stereo_depth.road import RoadEstimator
depth, road_calibration = _road_depth()
result = RoadEstimator().update(depth, road_calibration)
assert result.fit_ok and len(result.obstacles) == 1, (result.lost_reason, result.obstacles)
made = [name for name in road_kernels.__all__
        if getattr(road_kernels, name).__class__.__name__ == 'CPUDispatcher']
print(len(made), len(road_kernels.__all__))
"""


@needs_kernels
def test_a_kernel_module_imported_after_the_first_kernel_call_is_compiled_too():
    done = subprocess.run([sys.executable, '-c', _LATE_IMPORT], capture_output=True, text=True,
                          timeout=600, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    made, total = (int(n) for n in done.stdout.split())
    assert made == total == 7  # every road kernel, the images' checks included


# The warm-up must run every road kernel, or the first obstacle a node sees would compile the
# images' checks (seconds on a fresh install) inside its worker.
_WARM_UP_COVERS = """
from farm_stereo_depth.pipeline.warmup import warm_up
warm_up()
import farm_stereo_depth.road.kernels as road_kernels
cold = [name for name in road_kernels.__all__ if not getattr(road_kernels, name).signatures]
print(' '.join(cold) or 'none')
"""


@needs_kernels
def test_the_warm_up_makes_every_road_kernel():
    done = subprocess.run([sys.executable, '-c', _WARM_UP_COVERS], capture_output=True,
                          text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ['none']


# The loader waits for the owner's first frame before it loads (the load holds the interpreter
# lock for most of a second, which the first frame would otherwise share).
_LOADER_WAITS = """
import time
from farm_stereo_depth.pipeline import kernels
from farm_stereo_depth.pipeline.warmup import KernelLoader
loader = KernelLoader(child=False, first_frame_wait_s=600.0)
loader.start()
assert kernels.deferred()
time.sleep(1.5)
before = loader.status().state
loader.frame_done()
loaded = loader.wait(600.0)
swapped = loader.swap_in()
print(before, loaded, swapped, kernels.deferred())
loader.stop()
"""

_LOADER_WITHOUT_FRAMES = """
from farm_stereo_depth.pipeline.warmup import KernelLoader
loader = KernelLoader(child=False, first_frame_wait_s=0.5)
loader.start()
print(loader.wait(600.0))
loader.stop()
"""


@needs_kernels
def test_the_loader_waits_for_the_first_frame_then_loads():
    done = subprocess.run([sys.executable, '-c', _LOADER_WAITS], capture_output=True, text=True,
                          timeout=900, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ['loading', 'True', 'True', 'False']


@needs_kernels
def test_without_a_frame_the_loader_loads_after_its_wait():
    done = subprocess.run([sys.executable, '-c', _LOADER_WITHOUT_FRAMES], capture_output=True,
                          text=True, timeout=900, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ['True']
