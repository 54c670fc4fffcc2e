"""The bipose network as `torch.nn.Module`s (`crates/model/src/network.rs` and the layers of
`crates/nn`, `crates/attention`), batched over a leading dimension B.

Parameter names and layouts are bipose's (`cnn.stem.weight [o, i, k, k]`,
`scene_encoder.geo1.weight [out, in]`, `psn.scene.l1.bias`, `attention.log_tau [1]`,
`head_reg.l4.weight [num_obj·k, h₃]`, …), so `BiPoseNet(cfg).load_state_dict(weights,
strict=True)` takes a bipose checkpoint as it is. A pointwise Conv1d of the reference is a
`nn.Linear` on `[B, N, C]`.

Inputs of :meth:`BiPoseNet.forward` (one sample per row of B):

- `rgb [B, 3, S, S]` the colour crop, `choose [B, N]` (int64) the flat crop pixel of each point,
- `points`, `normals [B, N, 3]` the scene points (metres, centred on their centroid) and normals,
- `model_points`, `model_normals`, `model_colors [B, N, 3]` the object model,
- `cls [B]` (int64) the object's class index (its position in `object_ids`).

Outputs (a dict): `s2m_xyz`, `s2m_nrm`, `trans`, `m2s_xyz`, `m2s_nrm [B, N, 3]`, `quat [B, N, 4]`,
`rot [B, N, 3, 3]`, and with attention `attention`, `attention_logits [B, N, N]`.
"""

from __future__ import annotations

import math
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from . import config as C
from .geometry import (
    OUT_EPS,
    cloud_diameter,
    invariant_features,
    normalize_rows,
    quat_from_matrices,
    quat_to_matrices,
    sixd_to_matrices,
)

#: LayerNorm epsilon of the ConvNeXt layers.
LN_EPS = 1e-6
#: Row normalisation epsilon of the PSN and GCCN features.
NORM_EPS = 1e-8


def split_linear(layer: nn.Linear, parts: Sequence[torch.Tensor], bias: bool = True) -> torch.Tensor:
    """`layer(cat(parts, -1))` with `[B, 1, c]` parts broadcast over the points, computed per block
    (a broadcast part costs one row, `bipose_nn::split_linear`). Parts are `[B, N, c]` or `[B, 1, c]`."""
    w = layer.weight
    off = 0
    point_sum: Optional[torch.Tensor] = None
    row: Optional[torch.Tensor] = None
    for x in parts:
        c = x.shape[-1]
        y = F.linear(x, w[:, off : off + c])
        off += c
        if x.shape[-2] == 1:
            row = y if row is None else row + y
        else:
            point_sum = y if point_sum is None else point_sum + y
    if off != w.shape[1]:
        raise ValueError(f"parts add up to {off} channels, the layer takes {w.shape[1]}")
    if bias and layer.bias is not None:
        row = layer.bias if row is None else row + layer.bias
    if point_sum is None:
        return row
    return point_sum if row is None else point_sum + row


class ConvNextBlock(nn.Module):
    """`y = x + γ ⊙ pw2(gelu(pw1(LN(dw(x)))))` (`dw`, `norm`, `pw1`, `pw2`, `gamma`)."""

    def __init__(self, c: int, expansion: int, kernel: int, layer_scale_init: float):
        super().__init__()
        self.dw = nn.Conv2d(c, c, kernel, padding=kernel // 2, groups=c)
        self.norm = nn.LayerNorm(c, eps=LN_EPS)
        self.pw1 = nn.Linear(c, c * expansion)
        self.pw2 = nn.Linear(c * expansion, c)
        self.gamma = nn.Parameter(torch.full((c,), float(layer_scale_init)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.dw(x).permute(0, 2, 3, 1)  # [B, H, W, C]
        y = self.pw2(F.gelu(self.pw1(self.norm(y)))) * self.gamma
        return x + y.permute(0, 3, 1, 2)


def channel_norm(norm: nn.LayerNorm, x: torch.Tensor) -> torch.Tensor:
    """LayerNorm over the channels of every pixel of `[B, C, H, W]`."""
    return norm(x.permute(0, 2, 3, 1)).permute(0, 3, 1, 2)


class ColourCnn(nn.Module):
    """The ConvNeXt-style colour encoder with its small decoder (`bipose_nn::ColourCnn`)."""

    def __init__(self, cfg: dict):
        super().__init__()
        c1, c2, e = cfg["c1"], cfg["c2"], cfg["emb"]
        blk = lambda c: ConvNextBlock(c, cfg["expansion"], cfg["kernel"], cfg["layer_scale_init"])
        self.align_corners = bool(cfg["align_corners"])
        self.emb = e
        self.stem = nn.Conv2d(3, c1, 4, stride=4)
        self.stem_norm = nn.LayerNorm(c1, eps=LN_EPS)
        self.stage1 = nn.ModuleList([blk(c1) for _ in range(cfg["blocks"])])
        self.down_norm = nn.LayerNorm(c1, eps=LN_EPS)
        self.down = nn.Conv2d(c1, c2, 2, stride=2)
        self.stage2 = nn.ModuleList([blk(c2) for _ in range(cfg["blocks"])])
        self.dec1 = nn.Conv2d(c1 + c2, c1, 3, padding=1)
        self.dec2 = nn.Conv2d(c1, e, 3, padding=1)

    def trunk(self, rgb: torch.Tensor) -> torch.Tensor:
        """`[B, 3, S, S]` → the upsampled decoder map `[B, c₁, S, S]`."""
        h, w = rgb.shape[-2], rgb.shape[-1]
        x = channel_norm(self.stem_norm, self.stem(rgb))
        for b in self.stage1:
            x = b(x)
        skip = x
        x = self.down(channel_norm(self.down_norm, x))
        for b in self.stage2:
            x = b(x)
        x = F.interpolate(x, size=(h // 4, w // 4), mode="bilinear", align_corners=self.align_corners)
        x = F.gelu(self.dec1(torch.cat([x, skip], dim=1)))
        return F.interpolate(x, size=(h, w), mode="bilinear", align_corners=self.align_corners)

    def forward(self, rgb: torch.Tensor) -> torch.Tensor:
        """The full embedding map `[B, E, S, S]`."""
        return self.dec2(self.trunk(rgb))

    def forward_at(self, rgb: torch.Tensor, choose: torch.Tensor) -> torch.Tensor:
        """The embedding at the `choose [B, N]` flat pixels only: `[B, N, E]` (the last 3×3
        convolution evaluated at those pixels, as `ColourCnn::forward_at`)."""
        u = self.trunk(rgb)  # [B, c1, S, S]
        b, c, h, w = u.shape
        up = F.pad(u, (1, 1, 1, 1)).reshape(b, c, (h + 2) * (w + 2))
        v, x = choose // w, choose % w  # [B, N]
        ky = torch.arange(3, device=rgb.device).reshape(1, 1, 3, 1)
        kx = torch.arange(3, device=rgb.device).reshape(1, 1, 1, 3)
        idx = (v.reshape(b, -1, 1, 1) + ky) * (w + 2) + (x.reshape(b, -1, 1, 1) + kx)  # [B, N, 3, 3]
        n = choose.shape[1]
        idx = idx.reshape(b, 1, n * 9).expand(b, c, n * 9)
        nb = torch.gather(up, 2, idx).reshape(b, c, n, 9)  # [B, c1, N, 9]
        wk = self.dec2.weight.reshape(self.emb, c, 9)
        return torch.einsum("bcnt,ect->bne", nb, wk) + self.dec2.bias


class PointNetFusion(nn.Module):
    """The PointNet encoder with dense colour fusion (`bipose_nn::PointNetFusion`)."""

    def __init__(self, cfg: dict):
        super().__init__()
        w1, w2, w3, w4 = cfg["w1"], cfg["w2"], cfg["w3"], cfg["w4"]
        self.geo1 = nn.Linear(cfg["geo_in"], w1)
        self.geo2 = nn.Linear(w1, w2)
        self.col1 = nn.Linear(cfg["col_in"], w1)
        self.col2 = nn.Linear(w1, w2)
        self.glob1 = nn.Linear(2 * w2, w3)
        self.glob2 = nn.Linear(w3, w4)
        self.fuse = nn.Linear(2 * w1 + 2 * w2 + w4, cfg["out"])

    def forward(self, geo: torch.Tensor, col: torch.Tensor) -> torch.Tensor:
        """`geo [B, N, 6]`, `col [B, N, c]` → `[B, N, out]`."""
        g1 = F.relu(self.geo1(geo))
        e1 = F.relu(self.col1(col))
        g2 = F.relu(self.geo2(g1))
        e2 = F.relu(self.col2(e1))
        p1 = torch.cat([g1, e1], dim=-1)
        p2 = torch.cat([g2, e2], dim=-1)
        h = F.relu(self.glob2(F.relu(self.glob1(p2))))
        pool = h.mean(dim=1, keepdim=True)  # [B, 1, w4]
        return F.relu(split_linear(self.fuse, [p1, p2, pool]))


class Mlp(nn.ModuleList):
    """Linear layers `<prefix>.<k>` with ReLU between them (and after the last when `relu_last`)."""

    def __init__(self, dims: Sequence[int], relu_last: bool):
        super().__init__([nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:])])
        self.relu_last = relu_last

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        last = len(self) - 1
        for k, layer in enumerate(self):
            x = layer(x)
            if k < last or self.relu_last:
                x = F.relu(x)
        return x


class PsnBranch(nn.Module):
    """One branch of the pseudo-siamese network (`bipose_attention::PsnBranch`)."""

    def __init__(self, cfg: dict):
        super().__init__()
        self.l1 = nn.Linear(cfg["in_dim"], cfg["l1"])
        self.l2 = nn.Linear(cfg["l1"], cfg["l2"])
        self.l3 = nn.Linear(cfg["l1"] + cfg["l2"], cfg["l3"])
        self.l4 = nn.Linear(cfg["l3"], cfg["l4"])
        self.l5 = nn.Linear(cfg["l4"], cfg["l5"])
        self.out = nn.Linear(cfg["l1"] + cfg["l2"] + cfg["l3"] + 2 * cfg["l5"], cfg["out"])

    def local(self, x: torch.Tensor) -> Tuple[List[torch.Tensor], torch.Tensor]:
        """The per-point layers and the pooled vector `g [B, 1, l5]`."""
        l1 = F.relu(self.l1(x))
        l2 = F.relu(self.l2(l1))
        l3 = F.relu(self.l3(torch.cat([l1, l2], dim=-1)))
        l5 = F.relu(self.l5(F.relu(self.l4(l3))))
        return [l1, l2, l3], l5.mean(dim=1, keepdim=True)

    def finish(self, layers: List[torch.Tensor], g: torch.Tensor, g_other: torch.Tensor) -> torch.Tensor:
        """`normalize([l₁, l₂, l₃, g_own, g_other]·W_oᵀ + b_o)`: `[B, N, out]`."""
        return normalize_rows(split_linear(self.out, layers + [g, g_other]), NORM_EPS)


class Psn(nn.Module):
    def __init__(self, cfg: dict):
        super().__init__()
        self.scene = PsnBranch(cfg)
        self.model = PsnBranch(cfg)


class AttentionMap(nn.Module):
    """The logits `A·Bᵀ/τ`; τ fixed, or learnable as the parameter `log_tau [1]`."""

    def __init__(self, cfg: dict):
        super().__init__()
        t = cfg["temperature"]
        if t["kind"] == "learnable":
            self.log_tau = nn.Parameter(torch.tensor([math.log(float(np.float32(t["init"])))], dtype=torch.float32))
            self.inv_tau = None
        else:
            self.register_parameter("log_tau", None)
            # 1/τ in f32, as `mul_scalar(1.0 / tau)`.
            self.inv_tau = float(np.float32(1.0) / np.float32(t["tau"]))

    def logits(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        lg = torch.matmul(a, b.transpose(-1, -2))  # [B, N, M]
        if self.log_tau is not None:
            return lg * torch.exp(-self.log_tau)
        return lg * self.inv_tau


class Head(nn.Module):
    """`in → h₁ → h₂ → h₃ → num_obj·k`, the last layer's rows of the sample's class only."""

    def __init__(self, in_dim: int, hidden: Sequence[int], k: int, num_obj: int):
        super().__init__()
        a, b, c = hidden
        self.k, self.num_obj = k, num_obj
        self.l1 = nn.Linear(in_dim, a)
        self.l2 = nn.Linear(a, b)
        self.l3 = nn.Linear(b, c)
        self.l4 = nn.Linear(c, num_obj * k)

    def finish(self, h1: torch.Tensor, cls: torch.Tensor) -> torch.Tensor:
        """`h1 [B, N, h₁]` (after its ReLU), `cls [B]` → `[B, N, k]`."""
        h = F.relu(self.l3(F.relu(self.l2(h1))))
        w = self.l4.weight.reshape(self.num_obj, self.k, -1)[cls]  # [B, k, h3]
        b = self.l4.bias.reshape(self.num_obj, self.k)[cls]  # [B, k]
        return torch.matmul(h, w.transpose(1, 2)) + b.unsqueeze(1)

    def forward(self, parts: Sequence[torch.Tensor], cls: torch.Tensor) -> torch.Tensor:
        return self.finish(F.relu(split_linear(self.l1, parts)), cls)


class BiPoseNet(nn.Module):
    """The full network for a bipose model config (a `config.json` dict, see :mod:`.config`)."""

    def __init__(self, cfg: dict):
        super().__init__()
        cfg = C.normalize(cfg)
        self.cfg = cfg
        self.n_points = cfg["n_points"]
        att = cfg["attention"]
        self.cnn = ColourCnn(cfg["cnn"])
        self.scene_encoder = PointNetFusion(cfg["scene_encoder"])
        self.model_encoder = PointNetFusion(cfg["model_encoder"])
        self.source = att["source"]
        self.mode = att["mode"]
        self.for_matching = bool(att["for_matching"])
        self.for_regression = bool(att["for_regression"])
        self.invariant = att["psn_input"] == "invariant"
        self.psn = Psn(att["psn"]) if self.source == "psn" else None
        self.attention = AttentionMap(att["map"]) if self.source != "none" else None
        g = cfg["global"]
        fs, fm = cfg["scene_encoder"]["out"], cfg["model_encoder"]["out"]
        self.glob_s = Mlp([fs, g["g1"][0], g["g1"][1]], True)
        self.glob_p = Mlp([fs, g["gp"][0], g["gp"][1]], True)
        self.glob_m = Mlp([fm, g["g2"][0], g["g2"][1]], True)
        i_s, i_r, i_m = C.head_inputs(cfg)
        hid, no = cfg["heads"]["hidden"], C.num_obj(cfg)
        self.rot_width = C.rotation_width(cfg)
        self.sixd = cfg["heads"]["rotation"] == "6d"
        self.head_s2m = Head(i_s, hid, 6, no)
        self.head_reg = Head(i_r, hid, self.rot_width + 3, no)
        self.head_m2s = Head(i_m, hid, 6, no)

    def psn_inputs(self, points, normals, model_points, model_normals):
        """What the PSN branches see: `[xyz, normal]`, or the invariant descriptors of both clouds
        at the model cloud's diameter. Returns `(scene [B, N, c], model [B, N, c])`."""
        if not self.invariant:
            return torch.cat([points, normals], -1), torch.cat([model_points, model_normals], -1)
        with torch.no_grad():
            s = cloud_diameter(model_points)
            return (
                invariant_features(points, normals, s),
                invariant_features(model_points, model_normals, s),
            )

    def forward(
        self,
        rgb: torch.Tensor,
        points: torch.Tensor,
        normals: torch.Tensor,
        choose: torch.Tensor,
        model_points: torch.Tensor,
        model_normals: torch.Tensor,
        model_colors: torch.Tensor,
        cls: torch.Tensor,
    ) -> Dict[str, torch.Tensor]:
        xs = torch.cat([points, normals], dim=-1)  # [B, N, 6]
        xm = torch.cat([model_points, model_normals], dim=-1)  # [B, N, 6]
        emb = self.cnn.forward_at(rgb, choose)  # [B, N, E]
        f_s = self.scene_encoder(xs, emb)  # [B, N, D]
        f_m = self.model_encoder(xm, model_colors)  # [B, N, D]
        g2 = self.glob_m(f_m).mean(dim=1, keepdim=True)  # [B, 1, G2]

        logits = None
        if self.source == "psn":
            ps, pm = self.psn_inputs(points, normals, model_points, model_normals)
            s_l, s_g = self.psn.scene.local(ps)
            m_l, m_g = self.psn.model.local(pm)
            f_sa = self.psn.scene.finish(s_l, s_g, m_g)
            f_ma = self.psn.model.finish(m_l, m_g, s_g)
            logits = self.attention.logits(f_sa, f_ma)
        elif self.source == "gccn":
            logits = self.attention.logits(normalize_rows(f_s, NORM_EPS), normalize_rows(f_m, NORM_EPS))
        a_s = a_m = attention = None
        if logits is not None:
            attention = torch.softmax(logits, dim=-1)
            if self.mode == "rows":
                a_s, a_m = attention, attention.transpose(1, 2)
            else:
                mt = attention.transpose(1, 2)
                mt = mt / (mt.sum(dim=2, keepdim=True) + 1e-12)
                a_s = torch.matmul(attention, torch.cat([xm, f_m], -1))
                a_m = torch.matmul(mt, torch.cat([xs, f_s], -1))

        g1 = self.glob_s(f_s).mean(dim=1, keepdim=True)
        gp = self.glob_p(f_s).mean(dim=1, keepdim=True)

        parts = [f_s, g1] + ([a_s] if self.for_matching and a_s is not None else [])
        s2m = self.head_s2m(parts, cls)
        parts = [f_s, g2, gp] + ([a_s] if self.for_regression and a_s is not None else [])
        reg = self.head_reg(parts, cls)
        rw = self.rot_width
        if self.sixd:
            rot = sixd_to_matrices(reg[..., 0:6])
            quat = quat_from_matrices(rot.detach())
        else:
            quat = normalize_rows(reg[..., 0:4], OUT_EPS)
            rot = quat_to_matrices(quat)
        parts = [f_m, gp] + ([a_m] if self.for_matching and a_m is not None else [])
        m2s = self.head_m2s(parts, cls)
        out = {
            "s2m_xyz": s2m[..., 0:3],
            "s2m_nrm": normalize_rows(s2m[..., 3:6], OUT_EPS),
            "quat": quat,
            "rot": rot,
            "trans": points + reg[..., rw : rw + 3],
            "m2s_xyz": m2s[..., 0:3],
            "m2s_nrm": normalize_rows(m2s[..., 3:6], OUT_EPS),
        }
        if attention is not None:
            out["attention"] = attention
            out["attention_logits"] = logits
        return out

    @staticmethod
    def output_names(cfg: dict) -> List[str]:
        names = ["s2m_xyz", "s2m_nrm", "quat", "rot", "trans", "m2s_xyz", "m2s_nrm"]
        if C.normalize(cfg)["attention"]["source"] != "none":
            names += ["attention", "attention_logits"]
        return names
