"""Pipeline parameters from a YAML file: a plain mapping or a ROS 2 parameters file.

A ROS 2 parameters file (``node_name: ros__parameters: {...}`` or ``/**: ros__parameters:``) is
what ``--ros-args --params-file`` takes, so one file can tune both the node and the offline tools.
Keys that are not pipeline parameters (the node's own, such as ``queue_size``) are returned so
that the caller can say they were not used.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from farm_stereo_depth.pipeline import ParameterError, PipelineParams, parameter_specs

__all__ = ['load_pipeline_params']


def _flatten_ros(document: dict[str, Any]) -> dict[str, Any] | None:
    """Return the ``ros__parameters`` of the first node of a ROS 2 parameters file, if any."""
    for value in document.values():
        if isinstance(value, dict) and 'ros__parameters' in value:
            params = value['ros__parameters']
            return dict(params) if isinstance(params, dict) else {}
    return None


def load_pipeline_params(path: str | Path,
                         base: PipelineParams | None = None) -> tuple[PipelineParams, list[str]]:
    """Read pipeline parameters from ``path``; return them and the keys that were not used.

    Raises
    ------
    ParameterError
        The file cannot be read or parsed, or a pipeline parameter has a bad value.

    """
    try:
        text = Path(path).read_text(encoding='utf-8')
        document = yaml.safe_load(text)
    except (OSError, yaml.YAMLError) as error:
        msg = f'cannot read parameters file {path}: {error}'
        raise ParameterError(msg) from error
    if document is None:
        document = {}
    if not isinstance(document, dict):
        msg = f'parameters file {path} must hold a mapping, got {type(document).__name__}'
        raise ParameterError(msg)
    values = _flatten_ros(document)
    if values is None:
        values = document
    names = {spec.name for spec in parameter_specs()}
    ignored = sorted(k for k in values if k not in names)
    pipeline_values = {k: v for k, v in values.items() if k in names}
    specs = {spec.name: spec for spec in parameter_specs()}
    for key, value in list(pipeline_values.items()):
        # YAML writes 1.0 as 1 when a person types it so: accept integers for float parameters.
        if specs[key].type is float and isinstance(value, int) and not isinstance(value, bool):
            pipeline_values[key] = float(value)
    try:
        params = (base or PipelineParams()).with_changes(**pipeline_values)
    except ParameterError as error:
        msg = f'{path}: {error}'
        raise ParameterError(msg) from error
    return params, ignored
