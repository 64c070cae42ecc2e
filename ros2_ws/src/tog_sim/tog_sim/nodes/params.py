"""The tog_sim nodes' ROS parameters: generated from a config dataclass, or the sim node's own.

``ConfigParameters``: one parameter per field of a config dataclass of tog_sim's loader
(``tog_sim.config``; nested configs as ``a.b``, the field docstring as description), validated in
an on-set callback by the same loader that reads YAML, so a bad value is refused with its reason.
``SimParameters``: the sim node's parameters (mode, rates, camera, viewer), read at each configure.
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node

from tog_sim.config import ConfigError, field_docs, from_dict, to_dict


def _flat_fields(cls: type, prefix: str = "") -> list[tuple[str, typing.Any, str]]:
    """(dotted name, annotated type, docstring) for every leaf field of a config dataclass."""
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    out = []
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            out += _flat_fields(tp, f"{prefix}{f.name}.")
        else:
            out.append((f"{prefix}{f.name}", tp, docs.get(f.name, "")))
    return out


def _nest(flat: dict[str, typing.Any]) -> dict:
    nested: dict = {}
    for key, value in flat.items():
        parts = key.split(".")
        d = nested
        for p in parts[:-1]:
            d = d.setdefault(p, {})
        d[parts[-1]] = list(value) if isinstance(value, tuple) else value
    return nested


class ConfigParameters:
    """Declare one ROS parameter per config field; keep ``self.config`` valid and current.

    ``on_change(config)`` is called after an accepted change. A change that the config's own
    validation refuses is rejected with the ConfigError's message as the reason.
    """

    def __init__(self, node: Node, cls: type, prefix: str = "", initial=None,
                 on_change: Callable[[typing.Any], None] | None = None):
        self._node, self._cls, self._prefix, self._on_change = node, cls, prefix, on_change
        self.config = initial if initial is not None else cls()
        flat_defaults = self._flatten(to_dict(self.config))
        self._names = []
        for name, _tp, doc in _flat_fields(cls):
            value = flat_defaults[name]
            if value is None:
                value = ""  # ROS parameters have no None: empty string stands for "unset"
            node.declare_parameter(prefix + name, value, ParameterDescriptor(description=doc))
            self._names.append(name)
        self.config = self._build({n: node.get_parameter(prefix + n).value for n in self._names})
        node.add_on_set_parameters_callback(self._on_set)

    @staticmethod
    def _flatten(d: dict, prefix: str = "") -> dict:
        out = {}
        for k, v in d.items():
            if isinstance(v, dict):
                out.update(ConfigParameters._flatten(v, f"{prefix}{k}."))
            else:
                out[f"{prefix}{k}"] = v
        return out

    def _build(self, flat: dict):
        hints = {n: tp for n, tp, _ in _flat_fields(self._cls)}
        cleaned = {}
        for name, value in flat.items():
            if value == "" and type(None) in typing.get_args(hints[name]):
                value = None
            cleaned[name] = value
        return from_dict(self._cls, _nest(cleaned))

    def _on_set(self, params) -> SetParametersResult:
        flat = {n: self._node.get_parameter(self._prefix + n).value for n in self._names}
        for p in params:
            if p.name.startswith(self._prefix) and p.name[len(self._prefix):] in flat:
                flat[p.name[len(self._prefix):]] = p.value
        try:
            candidate = self._build(flat)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.config = candidate
        if self._on_change is not None:
            self._on_change(candidate)
        return SetParametersResult(successful=True)


@dataclass(frozen=True)
class SimParameters:
    """The sim node's ROS parameters, declared with their descriptions at construction and read
    (validated) at each configure."""

    mode: str
    real_time_factor: float
    republish_period_s: float
    env_config: str
    camera_hz: float
    camera_size: list[int]
    tf_hz: float
    viewer: bool
    viewer_hz: float

    @staticmethod
    def declare(node: Node) -> None:
        """Declare them on ``node`` (a value of the wrong type raises rclpy's ParameterException)."""
        p = node.declare_parameter
        p("mode", "lockstep", ParameterDescriptor(description="lockstep or realtime"))
        p("real_time_factor", 1.0, ParameterDescriptor(description="realtime mode speed"))
        p("republish_period_s", 0.1, ParameterDescriptor(
            description="lockstep: republish the state this often while waiting for commands (s)"))
        p("env_config", "", ParameterDescriptor(description="EnvConfig YAML; empty = defaults"))
        p("camera_hz", 0.0, ParameterDescriptor(
            description="publish the workspace camera (sensor_msgs/CompressedImage, JPEG) at this sim-time "
                        "rate; 0 = off; rendered only while someone subscribes"))
        p("camera_size", [320, 240], ParameterDescriptor(description="camera image width, height"))
        p("tf_hz", 0.0, ParameterDescriptor(
            description="publish /tf at this sim-time rate (Hz; rounded to whole control periods); "
                        "0 = every control step", dynamic_typing=True))
        p("viewer", False, ParameterDescriptor(
            description="open MuJoCo's passive viewer on the sim (needs a display; the physics is untouched)"))
        p("viewer_hz", 30.0, ParameterDescriptor(description="viewer refresh rate (Hz)", dynamic_typing=True))

    @classmethod
    def read(cls, node: Node) -> SimParameters:
        """Their current values on ``node``; ValueError naming a bad value."""
        def get(name):
            return node.get_parameter(name).value

        mode = get("mode")
        if mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode must be lockstep or realtime, got {mode!r}")
        params = cls(mode=mode, real_time_factor=float(get("real_time_factor")),
                     republish_period_s=float(get("republish_period_s")), env_config=get("env_config"),
                     camera_hz=float(get("camera_hz")), camera_size=list(get("camera_size")),
                     tf_hz=float(get("tf_hz")), viewer=bool(get("viewer")), viewer_hz=float(get("viewer_hz")))
        if not (params.tf_hz >= 0.0 and np.isfinite(params.tf_hz)):
            raise ValueError(f"tf_hz must be a finite rate >= 0 Hz (0 = every control step), got {params.tf_hz!r}")
        if not (params.real_time_factor > 0.0 and np.isfinite(params.real_time_factor)):
            raise ValueError(f"real_time_factor must be a finite speed > 0, got {params.real_time_factor!r}")
        if not (params.republish_period_s > 0.0 and np.isfinite(params.republish_period_s)):
            raise ValueError(f"republish_period_s must be a finite period > 0 s, got {params.republish_period_s!r}")
        return params
