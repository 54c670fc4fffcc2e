"""The training loss (`crates/model/src/losses.rs`, `train_step.rs`, `bipose_attention::loss`).

`L = φ₁·L_d + φ₂·L_s + φ₃·L_m + φ₄·L_att (+ w_r·L_r)` per sample; like bipose (and BiCo-Net) the
losses of the samples of one optimiser step are summed, not averaged.
"""

from __future__ import annotations

from typing import Dict, List, Optional, Sequence

import torch

from . import targets as T

#: Added under the square root of every distance.
DIST_EPS = 1e-12

LOSS_NAMES = ("total", "pose", "s2m", "m2s", "att", "rot")


def mean_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    d = a - b
    return ((d * d).sum(-1) + DIST_EPS).sqrt().mean()


def correspondence_loss(xyz, nrm, xyz_t, nrm_t, eps: float) -> torch.Tensor:
    return mean_distance(xyz, xyz_t) + mean_distance(nrm, nrm_t) * eps


def pose_loss(rot: torch.Tensor, trans: torch.Tensor, points: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """`mean_{k,m} ‖R_k·p_m + t_k − y_{k,m}‖`: `rot [N, 3, 3]`, `trans [N, 3]`, `points [M, 3]`,
    `target [N or 1, 3, M]`."""
    pred = torch.matmul(rot, points.T) + trans.unsqueeze(-1)  # [N, 3, M]
    d = pred - target
    return ((d * d).sum(1) + DIST_EPS).sqrt().mean()


def rotation_loss(rot: torch.Tensor, r_gt: torch.Tensor) -> torch.Tensor:
    d = rot - r_gt.to(rot.dtype)
    return (d * d).sum() / max(rot.shape[0], 1)


def row_distribution(w: torch.Tensor, power: float) -> torch.Tensor:
    p = w.clamp(min=0.0)
    if power != 1.0:
        p = p.pow(power)
    s = p.sum(-1, keepdim=True)
    ok = (s > 0) & torch.isfinite(s)
    return torch.where(ok, p / torch.where(ok, s, torch.ones_like(s)), torch.full_like(p, 1.0 / p.shape[-1]))


def attention_kl(logits: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
    n = max(logits.shape[0], 1)
    neg_entropy = torch.where(p > 0, p * torch.log(torch.where(p > 0, p, torch.ones_like(p))), torch.zeros_like(p)).sum() / n
    cross = (torch.log_softmax(logits, dim=-1) * p).sum() * (-1.0 / n)
    return cross + neg_entropy.detach()


def attention_mse(m: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    d = m - w
    return (d * d).mean()


def sample_loss(cfg: dict, out: Dict[str, torch.Tensor], b: int, sample: dict, epoch: int):
    """The loss of row `b` of a batched forward `out`. `sample` holds the row's `points`,
    `normals`, `model_points`, `model_normals [N, 3]`, `gt_r [3, 3]`, `gt_t [3]` (centred, f64 or
    f32), `symmetric` (bool) and optionally `symmetries` (a list of 3×3). Returns
    `(total, {name: float})`."""
    lc = cfg["loss"]
    o = {k: v[b] for k, v in out.items()}
    r_gt = sample["gt_r"].double()
    t_gt = sample["gt_t"].double()
    sym = bool(sample["symmetric"]) and epoch >= lc["symmetric_from_epoch"]
    if sym:
        r_est, t_est = T.mean_regression_pose(o["quat"].detach(), o["trans"].detach())
        if lc["symmetric_targets"] == "self_pose":
            r_tg, t_tg = r_est, t_est
        else:
            r_tg, t_tg = T.nearest_symmetric_pose(r_gt, t_gt, sample.get("symmetries"), r_est)
    else:
        r_tg, t_tg = r_gt, t_gt
    with_att = "attention" in o
    s2m_x, s2m_n, m2s_x, m2s_n, w = T.correspondence_targets(
        cfg, sample["points"], sample["normals"], sample["model_points"], sample["model_normals"], r_tg, t_tg, with_att
    )
    eps = lc["normal_weight"]
    l_s = correspondence_loss(o["s2m_xyz"], o["s2m_nrm"], s2m_x, s2m_n, eps)
    l_m = correspondence_loss(o["m2s_xyz"], o["m2s_nrm"], m2s_x, m2s_n, eps)
    m = min(lc["loss_points"], sample["model_points"].shape[0])
    pts = sample["model_points"][:m].float()
    rf, tf = r_gt.float(), t_gt.float()
    gt_pts = pts[:, 0:1] * rf[:, 0] + pts[:, 1:2] * rf[:, 1] + pts[:, 2:3] * rf[:, 2] + tf  # [M, 3]
    if sym:
        target = T.adds_target(o["quat"].detach(), o["trans"].detach(), pts, gt_pts)
    else:
        target = gt_pts.T.unsqueeze(0)
    l_d = pose_loss(o["rot"], o["trans"], pts, target)
    phi = lc["phi"]
    total = l_d * phi[0] + l_s * phi[1] + l_m * phi[2]
    att = 0.0
    if with_att:
        if cfg["attention"]["loss"] == "mse":
            l_att = attention_mse(o["attention"], w)
        else:
            l_att = attention_kl(o["attention_logits"], row_distribution(w, cfg["attention"]["kl_target_power"]))
        att = float(l_att)
        total = total + l_att * phi[3]
    rot = 0.0
    rw = lc["rotation_weight"]
    if not bool(sample["symmetric"]):
        r_target = r_gt
    elif sym and lc["symmetric_targets"] == "nearest_symmetry":
        r_target = r_tg
    else:
        r_target = None
    if rw > 0 and r_target is not None:
        l_r = rotation_loss(o["rot"], r_target.float())
        rot = float(l_r)
        total = total + l_r * rw
    parts = {"total": float(total), "pose": float(l_d), "s2m": float(l_s), "m2s": float(l_m), "att": att, "rot": rot}
    return total, parts


def batch_loss(cfg: dict, out: Dict[str, torch.Tensor], samples: Sequence[dict], epoch: int):
    """The summed loss over the rows of a batch and the per-sample breakdowns."""
    total = None
    parts: List[dict] = []
    for b, s in enumerate(samples):
        l, p = sample_loss(cfg, out, b, s, epoch)
        total = l if total is None else total + l
        parts.append(p)
    return total, parts
