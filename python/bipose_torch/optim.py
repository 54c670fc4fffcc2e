"""Adam with bipose's exact update (`crates/tensor/src/adam.rs`) and its state file.

Per parameter with gradient `g` at its own step `t`, in f32 with every operation rounded
separately (no fused multiply-add), so the update is bit-identical to bipose's:

- L2 weight decay `g ← g + λθ` (Adam), or decoupled `θ ← θ(1 − lr·λ)` (AdamW);
- `m ← β₁m + (1−β₁)g`, `v ← β₂v + ((1−β₂)g)g` (with `1−β` computed in f32);
- `θ ← θ − (lr/(1−β₁ᵗ))·m / (√v / √(1−β₂ᵗ) + ε)`, the bias corrections in f64.

The state is saved as bipose's `optimizer.safetensors` (`m.<name>`, `v.<name>`, metadata
`format = bipose-adam-v1`, `step_count`, `param_steps`, `config`), so a run can resume in either
implementation. (`torch.optim.Adam` differs in the last bits: it fuses `m + (1−β₁)g` and
computes `1−β` in f64.)
"""

from __future__ import annotations

import json
from typing import Dict, Iterable, List, Optional, Tuple

import numpy as np
import torch

from . import safetensors_io as st


def _f32(x: float) -> float:
    return float(np.float32(x))


def _rust_f32(x: float) -> str:
    """An f32 as Rust's `Display` writes it (shortest round trip, no exponent)."""
    return np.format_float_positional(np.float32(x), unique=True, trim="-")


class Adam(torch.optim.Optimizer):
    """`Adam(named_params, lr, betas, eps, weight_decay, decoupled_weight_decay)`; `named_params`
    is `model.named_parameters()` (the names key the state file). `step(lr=...)` overrides the
    learning rate for one step, as bipose's schedule passes it."""

    def __init__(self, named_params, lr: float = 1e-4, betas=(0.9, 0.999), eps: float = 1e-8, weight_decay: float = 0.0, decoupled_weight_decay: bool = False):
        named = list(named_params)
        self.names: Dict[int, str] = {id(p): n for n, p in named}
        defaults = dict(lr=lr, betas=betas, eps=eps, weight_decay=weight_decay, decoupled=decoupled_weight_decay)
        super().__init__([p for _, p in named], defaults)
        self.step_count = 0

    @torch.no_grad()
    def step(self, closure=None, lr: Optional[float] = None):
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        for group in self.param_groups:
            g_lr = _f32(group["lr"] if lr is None else lr)
            b1, b2 = (_f32(b) for b in group["betas"])
            eps, wd = _f32(group["eps"]), _f32(group["weight_decay"])
            c1 = _f32(np.float32(1.0) - np.float32(b1))
            c2 = _f32(np.float32(1.0) - np.float32(b2))
            for p in group["params"]:
                if p.grad is None:
                    continue
                g = p.grad
                stt = self.state[p]
                if not stt:
                    stt["m"] = torch.zeros_like(p, memory_format=torch.contiguous_format)
                    stt["v"] = torch.zeros_like(p, memory_format=torch.contiguous_format)
                    stt["steps"] = 0
                stt["steps"] += 1
                t = stt["steps"]
                bc1 = 1.0 - float(np.float64(b1)) ** t
                bc2 = 1.0 - float(np.float64(b2)) ** t
                step_size = _f32(g_lr / bc1)
                bc2_sqrt = _f32(bc2 ** 0.5)
                if group["decoupled"]:
                    p.mul_(_f32(np.float32(1.0) - np.float32(g_lr) * np.float32(wd)))
                elif wd != 0.0:
                    g = g + p * wd
                m, v = stt["m"], stt["v"]
                m.mul_(b1)
                m.add_(g * c1)
                v.mul_(b2)
                v.add_((g * c2) * g)
                upd = (m * step_size) / (v.sqrt() / bc2_sqrt + eps)
                p.sub_(upd)
        self.step_count += 1
        return loss

    def _named_state(self) -> List[Tuple[str, dict]]:
        out = []
        for group in self.param_groups:
            for p in group["params"]:
                s = self.state.get(p)
                if s:
                    out.append((self.names[id(p)], s))
        return out

    def bipose_state_bytes(self) -> bytes:
        """bipose's `optimizer.safetensors`."""
        tensors, steps = {}, {}
        for name, s in self._named_state():
            tensors[f"m.{name}"] = s["m"].detach().cpu().float()
            tensors[f"v.{name}"] = s["v"].detach().cpu().float()
            steps[name] = int(s["steps"])
        g = self.param_groups[0]
        meta = {
            "format": "bipose-adam-v1",
            "step_count": str(self.step_count),
            "param_steps": json.dumps(dict(sorted(steps.items())), separators=(",", ":")),
            "config": "lr={} beta1={} beta2={} eps={} weight_decay={} decoupled={}".format(
                _rust_f32(g["lr"]), _rust_f32(g["betas"][0]), _rust_f32(g["betas"][1]), _rust_f32(g["eps"]),
                _rust_f32(g["weight_decay"]), "true" if g["decoupled"] else "false",
            ),
        }
        return st.serialize(tensors, meta)

    def load_bipose_state(self, path_or_bytes) -> None:
        """Loads bipose's `optimizer.safetensors` (every named state must match a parameter)."""
        if isinstance(path_or_bytes, (bytes, bytearray)):
            tensors, meta = st.parse(bytes(path_or_bytes))
        else:
            tensors, meta = st.read(path_or_bytes)
        if meta.get("format") != "bipose-adam-v1":
            raise ValueError(f"optimizer state format {meta.get('format')!r}, expected bipose-adam-v1")
        steps = json.loads(meta["param_steps"])
        by_name = {self.names[id(p)]: p for g in self.param_groups for p in g["params"]}
        for name, n in steps.items():
            if name not in by_name:
                raise ValueError(f"state for unknown parameter {name}")
            p = by_name[name]
            m, v = tensors.pop(f"m.{name}"), tensors.pop(f"v.{name}")
            if tuple(m.shape) != tuple(p.shape) or tuple(v.shape) != tuple(p.shape):
                raise ValueError(f"state of {name}: shapes {m.shape}/{v.shape}, parameter is {tuple(p.shape)}")
            self.state[p] = {"m": torch.from_numpy(m).to(p.device), "v": torch.from_numpy(v).to(p.device), "steps": int(n)}
        if tensors:
            raise ValueError(f"unexpected tensor {sorted(tensors)[0]}")
        self.step_count = int(meta["step_count"])
