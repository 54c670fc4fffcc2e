"""Geometry inside the graph: the rotation-invariant PSN descriptors
(`crates/attention/src/invariant.rs`) and the rotation representations (`crates/model/src/quat.rs`).

Every function is batched over a leading dimension B, traceable (no data-dependent Python control
flow) and exportable to ONNX. The descriptors follow the Rust arithmetic operation for operation
(no fused multiply-adds), so the neighbourhoods (`‖q − p‖² < r²`) are the same point sets.
"""

from __future__ import annotations

import torch

#: Neighbourhood radius of the invariant descriptors as a fraction of the length scale.
RADIUS_FRACTION = 0.3
#: Normalisation epsilon of the outputs (`OUT_EPS`) and the 6D representation.
OUT_EPS = 1e-8


def _dot(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """`a₀b₀ + a₁b₁ + a₂b₂` over the last axis, in that order."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _pair_diffs(p: torch.Tensor) -> torch.Tensor:
    """`d[b, i, j] = p[b, j] − p[b, i]`: `[B, N, 3]` → `[B, N, N, 3]`."""
    return p.unsqueeze(1) - p.unsqueeze(2)


def cloud_diameter(p: torch.Tensor) -> torch.Tensor:
    """The largest distance between two points: `[B, N, 3]` → `[B]`."""
    d = _pair_diffs(p)
    dd = _dot(d, d)
    return dd.flatten(1).max(dim=1).values.sqrt()


def invariant_features(p: torch.Tensor, n: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """The 14 rotation-invariant descriptors per point (see `bipose_attention::invariant`).

    Shapes: `p`, `n`: `[B, N, 3]`, `scale`: `[B]` (the object diameter) → `[B, N, 14]`.
    """
    num = p.shape[1]
    c = p.double().sum(dim=1, keepdim=True).div(num).float()  # [B, 1, 3], f64 like Rust
    s = scale.reshape(-1, 1)  # [B, 1]
    to_c = p - c
    dc = _dot(to_c, to_c).sqrt()  # [B, N]
    o0 = dc / s
    safe_dc = torch.where(dc > 0, dc, torch.ones_like(dc))
    o1 = torch.where(dc > 0, _dot(n, to_c) / safe_dc, torch.zeros_like(dc))
    r = s * RADIUS_FRACTION  # [B, 1] (f32 product, as in Rust)
    r2 = (r * r).unsqueeze(-1)  # [B, 1, 1]
    d = _pair_diffs(p)  # [B, N, N, 3], d[i, j] = p_j − p_i
    dd = _dot(d, d)  # [B, N, N]
    idx = torch.arange(num, device=p.device)
    not_self = (idx.unsqueeze(0) != idx.unsqueeze(1)).unsqueeze(0)  # [1, N, N]
    mask = (dd < r2) & (dd != 0) & not_self
    length = torch.where(mask, dd, torch.ones_like(dd)).sqrt()  # [B, N, N]
    u = d / length.unsqueeze(-1)
    ni = n.unsqueeze(2)  # [B, N, 1, 3]
    nj = n.unsqueeze(1)  # [B, 1, N, 3]
    f = torch.stack(
        [length / r.unsqueeze(-1), _dot(ni, u), _dot(nj, u), _dot(ni.expand_as(u), nj.expand_as(u))],
        dim=-1,
    )  # [B, N, N, 4]
    m4 = mask.unsqueeze(-1)
    count = mask.sum(dim=2).unsqueeze(-1)  # [B, N, 1]
    has = count > 0
    zero = torch.zeros_like(f)
    total = torch.where(m4, f, zero).sum(dim=2)  # [B, N, 4]
    mean = torch.where(has, total / count.clamp(min=1).to(f.dtype), torch.zeros_like(total))
    big = torch.full_like(f, float("inf"))
    mx = torch.where(m4, f, -big).max(dim=2).values
    mn = torch.where(m4, f, big).min(dim=2).values
    mx = torch.where(has, mx, torch.zeros_like(mx))
    mn = torch.where(has, mn, torch.zeros_like(mn))
    return torch.cat([o0.unsqueeze(-1), o1.unsqueeze(-1), mean, mx, mn], dim=-1)


def normalize_rows(x: torch.Tensor, eps: float = OUT_EPS) -> torch.Tensor:
    """`x / max(‖x‖, eps)` over the last axis (`F.normalize`)."""
    return x / x.norm(dim=-1, keepdim=True).clamp(min=eps)


def quat_to_matrices(q: torch.Tensor) -> torch.Tensor:
    """Rotation matrices of unit quaternions (w, x, y, z): `[..., 4]` → `[..., 3, 3]`."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]

    def two(a, b):
        return a * b * 2.0

    xx, yy, zz = two(x, x), two(y, y), two(z, z)
    xy, xz, yz = two(x, y), two(x, z), two(y, z)
    wx, wy, wz = two(w, x), two(w, y), two(w, z)
    e = [
        1.0 - (yy + zz), xy - wz, xz + wy,
        xy + wz, 1.0 - (xx + zz), yz - wx,
        xz - wy, yz + wx, 1.0 - (xx + yy),
    ]
    return torch.stack(e, dim=-1).reshape(q.shape[:-1] + (3, 3))


def sixd_to_matrices(v: torch.Tensor) -> torch.Tensor:
    """The continuous 6D representation (Gram–Schmidt) → rotations: `[..., 6]` → `[..., 3, 3]`,
    columns `b₁ = a/‖a‖`, `b₂ = normalize(b − (b₁·b)b₁)`, `b₃ = b₁ × b₂`."""
    b1 = normalize_rows(v[..., 0:3])
    b = v[..., 3:6]
    dot = (b1 * b).sum(dim=-1, keepdim=True)
    b2 = normalize_rows(b - b1 * dot)
    b1x, b1y, b1z = b1[..., 0], b1[..., 1], b1[..., 2]
    b2x, b2y, b2z = b2[..., 0], b2[..., 1], b2[..., 2]
    b3x = b1y * b2z - b1z * b2y
    b3y = b1z * b2x - b1x * b2z
    b3z = b1x * b2y - b1y * b2x
    e = [b1x, b2x, b3x, b1y, b2y, b3y, b1z, b2z, b3z]
    return torch.stack(e, dim=-1).reshape(v.shape[:-1] + (3, 3))


def quat_from_matrices(r: torch.Tensor) -> torch.Tensor:
    """Unit quaternions (w ≥ 0) of rotation matrices by Shepperd's formula in f64, as
    `bipose_geom::rotation::quat_from_matrix`: `[..., 3, 3]` → `[..., 4]` (same dtype as `r`)."""
    m = r.double()

    def e(i, j):
        return m[..., i, j]

    trace = e(0, 0) + e(1, 1) + e(2, 2)
    one = torch.ones_like(trace)

    def safe(s):
        return torch.where(s != 0, s, one)

    s0 = 2.0 * (1.0 + trace).clamp(min=0.0).sqrt()
    q0 = torch.stack([0.25 * s0, (e(2, 1) - e(1, 2)) / safe(s0), (e(0, 2) - e(2, 0)) / safe(s0), (e(1, 0) - e(0, 1)) / safe(s0)], -1)
    s1 = 2.0 * (1.0 + e(0, 0) - e(1, 1) - e(2, 2)).clamp(min=0.0).sqrt()
    q1 = torch.stack([(e(2, 1) - e(1, 2)) / safe(s1), 0.25 * s1, (e(0, 1) + e(1, 0)) / safe(s1), (e(0, 2) + e(2, 0)) / safe(s1)], -1)
    s2 = 2.0 * (1.0 + e(1, 1) - e(0, 0) - e(2, 2)).clamp(min=0.0).sqrt()
    q2 = torch.stack([(e(0, 2) - e(2, 0)) / safe(s2), (e(0, 1) + e(1, 0)) / safe(s2), 0.25 * s2, (e(1, 2) + e(2, 1)) / safe(s2)], -1)
    s3 = 2.0 * (1.0 + e(2, 2) - e(0, 0) - e(1, 1)).clamp(min=0.0).sqrt()
    q3 = torch.stack([(e(1, 0) - e(0, 1)) / safe(s3), (e(0, 2) + e(2, 0)) / safe(s3), (e(1, 2) + e(2, 1)) / safe(s3), 0.25 * s3], -1)
    c0 = (trace > 0).unsqueeze(-1)
    c1 = ((e(0, 0) >= e(1, 1)) & (e(0, 0) >= e(2, 2))).unsqueeze(-1)
    c2 = (e(1, 1) >= e(2, 2)).unsqueeze(-1)
    q = torch.where(c0, q0, torch.where(c1, q1, torch.where(c2, q2, q3)))
    norm = q.norm(dim=-1, keepdim=True)
    ok = torch.isfinite(norm) & (norm > 0)
    ident = torch.cat([torch.ones_like(norm), torch.zeros_like(q[..., 1:])], dim=-1)
    sign = torch.where(q[..., :1] < 0, -torch.ones_like(norm), torch.ones_like(norm))
    q = torch.where(ok, q * sign / torch.where(ok, norm, torch.ones_like(norm)), ident)
    return q.to(r.dtype)
