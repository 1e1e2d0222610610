"""What the benchmark ran on: processor, cores, load, thread counts, library versions."""

from __future__ import annotations

import os
from pathlib import Path
import platform
from typing import Any

__all__ = ['machine_info']


def _cpu_model() -> str:
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.lower().startswith('model name'):
                return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or 'unknown'


def machine_info() -> dict[str, Any]:
    """Processor model, cores, load, OpenCV threads, versions and kernels, as JSON values."""
    import cv2
    import numpy as np
    import scipy

    from ..pipeline.kernels import jit_status

    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = []
    return {
        'cpu_model': _cpu_model(),
        'cpu_cores': os.cpu_count() or 0,
        'load_average_1_5_15_min': load,
        'opencv_threads': int(cv2.getNumThreads()),
        'opencv_version': cv2.__version__,
        'numpy_version': np.__version__,
        'scipy_version': scipy.__version__,
        'python_version': platform.python_version(),
        'compiled_kernels': jit_status(),
    }
