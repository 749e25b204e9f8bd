"""The CLI's defaults as a plain dict (the same file Hydra composes)."""

from __future__ import annotations

import os

import yaml

CONFIG_PATH = os.path.join(os.path.dirname(__file__), "conf", "config.yaml")


def flat_defaults(**overrides) -> dict:
    """``conf/config.yaml`` without Hydra's own section, plus ``overrides``.

    For programmatic use and tests: ``resolve(flat_defaults(env=...))``.
    ``run_dir``'s Hydra interpolation is replaced by ``runs/<env>``.
    """
    with open(CONFIG_PATH) as f:
        cfg = yaml.safe_load(f)
    cfg.pop("hydra", None)
    cfg.update(overrides)
    if "run_dir" not in overrides:
        cfg["run_dir"] = os.path.join("runs", str(cfg["env"]))
    return cfg
