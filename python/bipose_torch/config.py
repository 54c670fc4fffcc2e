"""The model config: bipose's `config.json` (`crates/model/src/config.rs`) as a plain dict.

Keys added to bipose after a checkpoint was written default to their old behaviour, as in Rust
(`attention.loss = mse`, `attention.kl_target_power = 1`, `attention.psn_input = geometry`,
`heads.rotation = quat`, `loss.rotation_weight = 0`). :func:`check` raises on values this port
does not know, naming the key.
"""

from __future__ import annotations

import copy
import json
import os
from typing import Any, Dict, Optional, Tuple

Config = Dict[str, Any]

_DEFAULTS = {
    ("attention", "loss"): "mse",
    ("attention", "kl_target_power"): 1.0,
    ("attention", "psn_input"): "geometry",
    ("heads", "rotation"): "quat",
    ("loss", "rotation_weight"): 0.0,
}

_CHOICES = {
    ("attention", "source"): ("psn", "gccn", "none"),
    ("attention", "mode"): ("rows", "weighted"),
    ("attention", "loss"): ("mse", "kl"),
    ("attention", "psn_input"): ("geometry", "invariant"),
    ("heads", "rotation"): ("quat", "6d"),
    ("loss", "symmetric_targets"): ("self_pose", "nearest_symmetry"),
}

#: Channels of the invariant PSN input (`bipose_attention::INVARIANT_DIM`).
INVARIANT_DIM = 14


class ConfigError(ValueError):
    """A config value this port cannot build; the message names the key."""


def normalize(cfg: Config) -> Config:
    """A copy of `cfg` with the defaults of optional keys filled in, checked."""
    c = copy.deepcopy(cfg)
    for (sec, key), v in _DEFAULTS.items():
        c.setdefault(sec, {}).setdefault(key, v)
    check(c)
    return c


def check(c: Config) -> None:
    for (sec, key), allowed in _CHOICES.items():
        v = c[sec][key]
        if v not in allowed:
            raise ConfigError(f"{sec}.{key}: {v!r} is not one of {allowed}")
    t = c["attention"]["map"]["temperature"]
    if t.get("kind") not in ("fixed", "learnable"):
        raise ConfigError(f"attention.map.temperature.kind: {t.get('kind')!r}")
    want = INVARIANT_DIM if c["attention"]["psn_input"] == "invariant" else 6
    if c["attention"]["psn"]["in_dim"] != want:
        raise ConfigError(
            f"attention.psn.in_dim: psn_input {c['attention']['psn_input']} needs {want}, "
            f"got {c['attention']['psn']['in_dim']}"
        )
    if c["crop_size"] % 8 != 0 or c["crop_size"] <= 0:
        raise ConfigError(f"crop_size: must be a positive multiple of 8, got {c['crop_size']}")
    if c["scene_encoder"]["col_in"] != c["cnn"]["emb"]:
        raise ConfigError("scene_encoder.col_in: must equal cnn.emb")
    if c["attention"]["source"] == "gccn" and c["scene_encoder"]["out"] != c["model_encoder"]["out"]:
        raise ConfigError("attention.source: gccn needs scene_encoder.out == model_encoder.out")


def load_config(path: str) -> Config:
    """Reads a `config.json` (a checkpoint's, or `configs/model-*.json`)."""
    with open(path) as f:
        return normalize(json.load(f))


def _configs_dir() -> Optional[str]:
    here = os.path.dirname(os.path.abspath(__file__))
    for d in (os.environ.get("BIPOSE_CONFIGS"), os.path.join(here, "..", "..", "configs")):
        if d and os.path.isdir(d):
            return d
    return None


def preset(name: str) -> Config:
    """A named preset (`tiny`, `small`, `cpu`, `paper`) from the repository's `configs/model-<name>.json`
    (or `$BIPOSE_CONFIGS`)."""
    d = _configs_dir()
    if d is None:
        raise FileNotFoundError("no configs/ folder found; set BIPOSE_CONFIGS")
    return load_config(os.path.join(d, f"model-{name}.json"))


def has_attention(c: Config) -> bool:
    return c["attention"]["source"] != "none"


def num_obj(c: Config) -> int:
    return len(c["object_ids"])


def rotation_width(c: Config) -> int:
    return 6 if c["heads"]["rotation"] == "6d" else 4


def attention_widths(c: Config) -> Tuple[int, int]:
    """Widths of `a_s` and `a_m`."""
    if c["attention"]["mode"] == "rows":
        return c["n_points"], c["n_points"]
    return 6 + c["model_encoder"]["out"], 6 + c["scene_encoder"]["out"]


def head_inputs(c: Config) -> Tuple[int, int, int]:
    """Input widths of the heads (s2m, reg, m2s), as `ModelConfig::head_inputs`."""
    att = has_attention(c)
    ws, wm = attention_widths(c)
    a = c["attention"]
    a_s_m = ws if att and a["for_matching"] else 0
    a_s_r = ws if att and a["for_regression"] else 0
    a_m = wm if att and a["for_matching"] else 0
    fs, fm = c["scene_encoder"]["out"], c["model_encoder"]["out"]
    g = c["global"]
    return (fs + g["g1"][1] + a_s_m, fs + g["g2"][1] + g["gp"][1] + a_s_r, fm + g["gp"][1] + a_m)


def to_json(c: Config) -> str:
    return json.dumps(c, indent=2)
