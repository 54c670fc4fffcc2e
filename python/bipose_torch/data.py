"""Training data as safetensors shards.

A shard holds K preprocessed samples (the network's inputs plus the centred GT pose):

| tensor | shape | dtype |
|---|---|---|
| `rgb` | `[K, 3, S, S]` | F32 |
| `points`, `normals` | `[K, N, 3]` (centred camera frame) | F32 |
| `choose` | `[K, N]` flat crop pixels | I64 (or F32) |
| `obj_id` | `[K]` | I64 (or F32) |
| `gt_r` | `[K, 3, 3]` model → camera rotation | F32 or F64 |
| `gt_t` | `[K, 3]` translation minus the scene centroid | F32 or F64 |
| `symmetric` | `[K]` (optional, default 0) | U8 / BOOL / F32 |

The object models come from an `objects.json` in bipose's checkpoint format (`obj_id`, `points`,
`normals`, `colors`, `symmetric`, optionally `symmetries`: a list of 3×3 rotations).
"""

from __future__ import annotations

import glob
import os
from typing import Dict, List, Sequence

import numpy as np
import torch

from . import safetensors_io as st

FIELDS = ("rgb", "points", "normals", "choose", "obj_id", "gt_r", "gt_t")


def write_shard(path: str, samples: Sequence[dict]) -> None:
    """Writes samples (dicts of the per-sample arrays, without the K axis) as one shard."""
    out = {}
    for k in FIELDS + ("symmetric",):
        vals = [np.asarray(s.get(k, 0)) for s in samples]
        a = np.stack(vals)
        if k in ("choose", "obj_id"):
            a = a.astype(np.int64)
        elif k == "symmetric":
            a = a.astype(np.uint8)
        elif k in ("gt_r", "gt_t"):
            a = a.astype(np.float64)
        else:
            a = a.astype(np.float32)
        out[k] = a
    st.save(path, out)


class ShardSet:
    """Every sample of a list of shard files (or a folder / glob of `*.safetensors`), in memory."""

    def __init__(self, paths):
        if isinstance(paths, str):
            paths = sorted(glob.glob(os.path.join(paths, "*.safetensors"))) if os.path.isdir(paths) else sorted(glob.glob(paths))
        if not paths:
            raise FileNotFoundError("no shards")
        parts: Dict[str, List[np.ndarray]] = {}
        for p in paths:
            t, _ = st.read(p)
            k = t["rgb"].shape[0]
            t.setdefault("symmetric", np.zeros(k, np.uint8))
            for f in FIELDS + ("symmetric",):
                if f not in t:
                    raise ValueError(f"{p}: missing tensor {f}")
                parts.setdefault(f, []).append(t[f])
        self.t = {f: np.concatenate(v) for f, v in parts.items()}
        self.n = self.t["rgb"].shape[0]

    def __len__(self) -> int:
        return self.n

    def batch(self, idx: Sequence[int], objects: Dict[int, dict], class_of: Dict[int, int], device) -> tuple:
        """`(network inputs, per-sample loss inputs)` for the samples `idx`."""
        ix = np.asarray(idx, dtype=np.int64)
        f32 = lambda a: torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32)).to(device)
        oids = [int(o) for o in self.t["obj_id"][ix]]
        model = lambda key: f32(np.stack([np.asarray(objects[o][key], np.float32) for o in oids]))
        inp = dict(
            rgb=f32(self.t["rgb"][ix]),
            points=f32(self.t["points"][ix]),
            normals=f32(self.t["normals"][ix]),
            choose=torch.from_numpy(self.t["choose"][ix].astype(np.int64)).to(device),
            model_points=model("points"),
            model_normals=model("normals"),
            model_colors=model("colors"),
            cls=torch.tensor([class_of[o] for o in oids], dtype=torch.long, device=device),
        )
        samples = []
        for b, (i, o) in enumerate(zip(ix, oids)):
            samples.append({
                "points": inp["points"][b], "normals": inp["normals"][b],
                "model_points": inp["model_points"][b], "model_normals": inp["model_normals"][b],
                "gt_r": torch.from_numpy(np.asarray(self.t["gt_r"][i], np.float64)).to(device),
                "gt_t": torch.from_numpy(np.asarray(self.t["gt_t"][i], np.float64)).to(device),
                "symmetric": bool(self.t["symmetric"][i]) or bool(objects[o].get("symmetric", False)),
                "symmetries": objects[o].get("symmetries"),
            })
        return inp, samples
