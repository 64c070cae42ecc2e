"""The shared configuration loader: defaults, YAML, unknown keys, types, nesting, round trip."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import pytest

from tog_sim.config import (
    ConfigError,
    config_hash,
    field_docs,
    from_dict,
    load_config,
    override,
    save_config,
    to_dict,
)


@dataclass(frozen=True)
class Gains:
    kp: float = 150.0
    """Position stiffness (N/m)."""
    damping_ratio: float = 1.0
    """Critical damping at 1."""

    def __post_init__(self):
        if self.kp <= 0:
            raise ValueError(f"kp must be positive, got {self.kp}")


@dataclass(frozen=True)
class Component:
    name: str = "osc"
    """Component name."""
    mode: Literal["joint", "pca", "vae"] = "vae"
    """Hand action space."""
    scales: tuple[float, ...] = (0.1, 0.1, 0.1)
    """Per-axis action scales."""
    steps: int = 10
    """Substeps."""
    gains: Gains = field(default_factory=Gains)
    """Nested gains."""
    targets_path: str | None = None
    """Optional path."""


def test_defaults_and_dict():
    assert load_config(Component) == Component()
    cfg = load_config(Component, {"mode": "pca", "scales": [1, 2], "gains": {"kp": 200}})
    assert cfg.mode == "pca" and cfg.scales == (1.0, 2.0) and cfg.gains == Gains(kp=200.0)


def test_unknown_key_lists_valid_keys():
    with pytest.raises(ConfigError, match=r"unknown key\(s\) 'kpp'; valid keys: kp, damping_ratio"):
        load_config(Component, {"gains": {"kpp": 1.0}})


@pytest.mark.parametrize(("data", "message"), [
    ({"steps": 2.5}, "steps: expected an integer"),
    ({"steps": True}, "steps: expected an integer"),
    ({"mode": "ik"}, "mode: 'ik' is not one of 'joint', 'pca', 'vae'"),
    ({"scales": "fast"}, "scales: expected a list"),
    ({"gains": {"kp": -1.0}}, "kp must be positive"),
    ({"gains": 3}, "expected a mapping"),
])
def test_bad_values_say_what_is_wrong(data, message):
    with pytest.raises(ConfigError, match=message):
        from_dict(Component, data)


def test_yaml_round_trip_and_hash(tmp_path):
    cfg = override(Component(), {"gains": {"damping_ratio": 0.7}, "targets_path": "t.json"})
    path = tmp_path / "c.yaml"
    save_config(cfg, path)
    again = load_config(Component, path)
    assert again == cfg
    assert config_hash(again) == config_hash(cfg) != config_hash(Component())
    assert to_dict(again)["gains"] == {"kp": 150.0, "damping_ratio": 0.7}


def test_bad_files(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(Component, tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("gains: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(Component, bad)


def test_field_docs():
    assert field_docs(Gains) == {"kp": "Position stiffness (N/m).", "damping_ratio": "Critical damping at 1."}


def test_package_uris_resolve_inside_installed_packages_and_fail_clearly():
    from tog_sim.config import ConfigError, resolve_resource
    from tog_sim.env import EnvConfig

    graph_env = resolve_resource("package://tog_sim/config/env.yaml")
    assert graph_env.is_file() and graph_env.parent.name == "config"
    cfg = load_config(EnvConfig, "package://tog_sim/config/env.yaml")
    assert cfg.hand_action_mode == "vae" and resolve_resource(cfg.targets_path).is_file()
    assert resolve_resource("relative/file.yaml") == Path("relative/file.yaml")
    with pytest.raises(ConfigError, match="not importable"):
        resolve_resource("package://no_such_package/x.yaml")
    with pytest.raises(ConfigError, match="package://<package>/<path"):
        resolve_resource("package://tog_sim")
