"""bipose checkpoint folders (`crates/model/src/checkpoint.rs`):

- `config.json`: the model config;
- `weights.safetensors`: every parameter under its name (metadata `bipose.config`, and with a
  training state `bipose.epochs_done`, `bipose.global_step`);
- `optimizer.safetensors` (optional): Adam's moments and step counts (:mod:`.optim`);
- `objects.json`: the model points, normals and colours per object;
- `state.json` (optional): the training counters.

:func:`save_checkpoint` replaces a folder atomically the way bipose does: the new folder is
written completely as `NAME.tmp<pid>/`, the old one renamed to `NAME.old<pid>/`, the new one
renamed into place, the old one removed.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np
import torch

from . import config as C
from . import safetensors_io as st
from .network import BiPoseNet

CONFIG_FILE = "config.json"
WEIGHTS_FILE = "weights.safetensors"
OPTIMIZER_FILE = "optimizer.safetensors"
OBJECTS_FILE = "objects.json"
STATE_FILE = "state.json"


@dataclass
class Checkpoint:
    """A loaded checkpoint folder."""

    dir: str
    cfg: dict
    net: BiPoseNet
    metadata: Dict[str, str]
    objects: List[dict]
    state: Optional[dict]
    config_text: str = ""
    extra: dict = field(default_factory=dict)

    def object(self, obj_id: int) -> dict:
        for o in self.objects:
            if o["obj_id"] == obj_id:
                return o
        raise KeyError(f"object {obj_id} not in {self.dir}/{OBJECTS_FILE}")

    def model_tensors(self, obj_id: int, device="cpu"):
        """`(points, normals, colors)` of an object as `[1, N, 3]` f32 tensors."""
        o = self.object(obj_id)
        t = lambda k: torch.tensor(o[k], dtype=torch.float32, device=device).unsqueeze(0)
        return t("points"), t("normals"), t("colors")


def state_dict_from_file(path: str) -> Dict[str, torch.Tensor]:
    tensors, _ = st.read(path)
    return {k: torch.from_numpy(v) for k, v in tensors.items()}


def load_checkpoint(dir: str, device="cpu") -> Checkpoint:
    """Reads a checkpoint folder and builds its network with the weights loaded strictly."""
    with open(os.path.join(dir, CONFIG_FILE)) as f:
        text = f.read()
    cfg = C.normalize(json.loads(text))
    net = BiPoseNet(cfg)
    tensors, meta = st.read(os.path.join(dir, WEIGHTS_FILE))
    net.load_state_dict({k: torch.from_numpy(v) for k, v in tensors.items()}, strict=True)
    net.to(device)
    with open(os.path.join(dir, OBJECTS_FILE)) as f:
        objects = json.load(f)
    n = cfg["n_points"]
    for o in objects:
        for k in ("points", "normals", "colors"):
            if len(o[k]) != n:
                raise ValueError(f"{dir}/{OBJECTS_FILE}: object {o['obj_id']}: {len(o[k])} {k}, expected {n}")
    sp = os.path.join(dir, STATE_FILE)
    state = None
    if os.path.isfile(sp):
        with open(sp) as f:
            state = json.load(f)
    return Checkpoint(dir=dir, cfg=cfg, net=net, metadata=meta, objects=objects, state=state, config_text=text)


def weights_bytes(net: torch.nn.Module, cfg: dict, state: Optional[dict] = None, metadata: Optional[dict] = None) -> bytes:
    """`weights.safetensors` of a network, with bipose's metadata."""
    meta = {"bipose.config": cfg.get("name", "")}
    if state is not None:
        meta["bipose.epochs_done"] = str(state["epochs_done"])
        meta["bipose.global_step"] = str(state["global_step"])
    if metadata:
        meta.update(metadata)
    sd = {k: v.detach().to("cpu", torch.float32) for k, v in net.state_dict().items()}
    return st.serialize(sd, meta)


def _write_json(path: str, value) -> None:
    st.write_atomic(path, json.dumps(value, indent=2).encode("utf-8"))


def save_checkpoint(
    dir: str,
    net: torch.nn.Module,
    cfg: dict,
    objects: List[dict],
    state: Optional[dict] = None,
    optimizer=None,
    config_text: Optional[str] = None,
) -> None:
    """Writes a checkpoint folder atomically (see the module doc). `optimizer`, when given, is a
    :class:`bipose_torch.optim.Adam` whose state goes to `optimizer.safetensors`."""
    dir = os.path.abspath(dir)
    parent, name = os.path.dirname(dir), os.path.basename(dir)
    os.makedirs(parent, exist_ok=True)
    pid = os.getpid()
    tmp = os.path.join(parent, f"{name}.tmp{pid}")
    old = os.path.join(parent, f"{name}.old{pid}")
    if os.path.exists(tmp):
        shutil.rmtree(tmp)
    os.makedirs(tmp)
    try:
        st.write_atomic(os.path.join(tmp, WEIGHTS_FILE), weights_bytes(net, cfg, state))
        if optimizer is not None:
            st.write_atomic(os.path.join(tmp, OPTIMIZER_FILE), optimizer.bipose_state_bytes())
        text = config_text if config_text is not None else C.to_json(cfg)
        st.write_atomic(os.path.join(tmp, CONFIG_FILE), text.encode("utf-8"))
        _write_json(os.path.join(tmp, OBJECTS_FILE), objects)
        if state is not None:
            _write_json(os.path.join(tmp, STATE_FILE), state)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if os.path.exists(dir):
        os.rename(dir, old)
    os.rename(tmp, dir)
    if os.path.exists(old):
        shutil.rmtree(old)
    for e in os.listdir(parent):
        for pre in (f"{name}.tmp", f"{name}.old"):
            rest = e[len(pre):]
            if e.startswith(pre) and rest.isdigit() and os.path.isdir(os.path.join(parent, e)):
                shutil.rmtree(os.path.join(parent, e), ignore_errors=True)
