"""Training targets (`crates/model/src/targets.rs`) and the PPF attention target
(`crates/ppf/src/target.rs`), per sample, outside the autograd graph.

The pose arithmetic is in f64 like the Rust code; the PPF target follows the Rust f32 loop
operation for operation, with the same polynomial arccosine, so `W` matches it to rounding.
"""

from __future__ import annotations

from typing import Optional, Tuple

import torch

from .geometry import quat_to_matrices

#: Distance below which a pair counts as coincident (its θ_d is 0).
COINCIDENT_EPS = 1e-9


def _unit_or_zero64(n: torch.Tensor) -> torch.Tensor:
    """`n / ‖n‖` in f64, the zero vector for a zero or non-finite normal."""
    n = n.double()
    ln = n.norm(dim=-1, keepdim=True)
    ok = (ln > 0) & torch.isfinite(ln)
    return torch.where(ok, n / torch.where(ok, ln, torch.ones_like(ln)), torch.zeros_like(n))


def fast_acos_f32(x: torch.Tensor) -> torch.Tensor:
    """The branch-free polynomial arccosine of the Rust PPF loop (f32)."""
    x = x.clamp(-1.0, 1.0)
    a = x.abs()
    cs = [-0.001262491, 0.00667009, -0.017088126, 0.03089188, -0.0501743, 0.08897899, -0.2145988]
    p = torch.full_like(a, cs[0])
    for c in cs[1:]:
        p = c + a * p
    p = 1.5707963267948966 + a * p
    r = (1.0 - a).sqrt() * p
    return torch.where(x < 0, 3.141592653589793 - r, r)


def ppf_target(sp: torch.Tensor, sn: torch.Tensor, mp: torch.Tensor, mn: torch.Tensor, ppf: dict) -> torch.Tensor:
    """`W [N_s, N_m]` from the scene points and normals in the model frame (`sp`, `sn`, f64) and
    the model points and normals (`mp`, `mn`)."""
    g = ppf["gamma"]
    g0 = float(torch.tensor(g[0] if ppf["use_d"] else 0.0, dtype=torch.float32))
    g1 = float(torch.tensor(g[1] if ppf["use_theta_d"] else 0.0, dtype=torch.float32))
    g2 = float(torch.tensor(g[2] if ppf["use_theta"] else 0.0, dtype=torch.float32))
    fold = bool(ppf["unoriented_normals"])
    m = mp.double().float()  # [M, 3]
    mnu = _unit_or_zero64(mn).float()
    p = sp.float()  # [N, 3]
    q = _unit_or_zero64(sn).float()
    dx = m[None, :, 0] - p[:, None, 0]
    dy = m[None, :, 1] - p[:, None, 1]
    dz = m[None, :, 2] - p[:, None, 2]
    d = (dx * dx + dy * dy + dz * dz).sqrt()
    c_t = q[:, None, 0] * mnu[None, :, 0] + q[:, None, 1] * mnu[None, :, 1] + q[:, None, 2] * mnu[None, :, 2]
    dot_d = q[:, None, 0] * dx + q[:, None, 1] * dy + q[:, None, 2] * dz
    eps = float(torch.tensor(COINCIDENT_EPS, dtype=torch.float32))
    c_d = torch.where(d < eps, torch.ones_like(d), dot_d / torch.where(d < eps, torch.ones_like(d), d))
    if fold:
        c_t, c_d = c_t.abs(), c_d.abs()
    denom = 1.0 + g0 * d
    denom = denom + g1 * fast_acos_f32(c_d)
    denom = denom + g2 * fast_acos_f32(c_t)
    return 1.0 / denom


def correspondence_targets(cfg: dict, scene_pts, scene_nrm, model_pts, model_nrm, r: torch.Tensor, t: torch.Tensor, with_attention: bool):
    """`(s2m_xyz, s2m_nrm, m2s_xyz, m2s_nrm, W or None)` for the pose `(r [3, 3], t [3])` (f64,
    model → centred camera): `x̂ = Rᵀ(x − t)`, `n̂ = Rᵀn`, `ŷ = R·y + t`, `m̂ = R·m`."""
    r, t = r.double(), t.double()
    sp = (scene_pts.double() - t) @ r  # rows Rᵀ(x − t)
    sn = scene_nrm.double() @ r
    yp = model_pts.double() @ r.T + t
    yn = model_nrm.double() @ r.T
    w = ppf_target(sp, sn, model_pts, model_nrm, cfg["ppf"]) if with_attention else None
    return sp.float(), sn.float(), yp.float(), yn.float(), w


def quat_matrices64(q: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (f64) of quaternions, normalised first (`quat_to_matrix`)."""
    q = q.double()
    q = q / q.norm(dim=-1, keepdim=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    e = [
        w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z,
    ]
    return torch.stack(e, -1).reshape(q.shape[:-1] + (3, 3))


def mean_regression_pose(quat: torch.Tensor, trans: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
    """BiCo-Net's self pose: the plain mean of the per-point rotations and translations (f64)."""
    return quat_matrices64(quat).mean(0), trans.double().mean(0)


def nearest_symmetric_pose(r_gt, t_gt, symmetries, r_est):
    best, best_r = float("inf"), r_gt
    for s in [torch.eye(3, dtype=torch.float64)] + [torch.as_tensor(x, dtype=torch.float64) for x in (symmetries or [])]:
        rr = r_gt.double() @ s
        d = float((rr - r_est).norm())
        if d < best:
            best, best_r = d, rr
    return best_r, t_gt


def adds_target(quat: torch.Tensor, trans: torch.Tensor, points: torch.Tensor, gt_points: torch.Tensor) -> torch.Tensor:
    """ADD-S targets `[N, 3, M]`: for pose k and loss point j, the GT-transformed point nearest
    to `R_k·p_j + t_k` (first index on ties)."""
    r = quat_matrices64(quat)  # [N, 3, 3]
    x = torch.einsum("kab,mb->kma", r, points.double()).float() + trans.float()[:, None, :]  # [N, M, 3]
    g = gt_points.float()
    d = (g[None, None, :, 0] - x[..., 0:1]) ** 2 + (g[None, None, :, 1] - x[..., 1:2]) ** 2
    d = d + (g[None, None, :, 2] - x[..., 2:3]) ** 2  # [N, M, M]
    idx = d.argmin(dim=-1)  # [N, M]
    return g[idx].permute(0, 2, 1).contiguous()
