"""A3: one training step against the Rust trainer: the loss (and each of its terms) within 1e-5 of
the total and the gradients within
1e-3 (relative to each gradient tensor's largest entry) of `sample_grads`, and Adam's update
bit-identical to bipose's."""

import os

import numpy as np
import pytest
import torch

from conftest import CASES, errors, read_fixture, record, sample_inputs
from bipose_torch import load_checkpoint
from bipose_torch.losses import LOSS_NAMES, sample_loss
from bipose_torch.optim import Adam

LOSS_TOL = 1e-5
GRAD_TOL = 1e-3


def train_sample(fx, k):
    i = sample_inputs(fx, k)
    return {
        "points": i["points"][0],
        "normals": i["normals"][0],
        "model_points": i["model_points"][0],
        "model_normals": i["model_normals"][0],
        "gt_r": torch.from_numpy(fx[f"t{k}.gt_r"]).double(),
        "gt_t": torch.from_numpy(fx[f"t{k}.gt_t"]).double(),
        "symmetric": bool(fx[f"t{k}.symmetric"][0]),
    }


@pytest.mark.parametrize("case", [c for c in CASES if c not in ("paper",)])
def test_loss_and_gradients_match_rust(case, fixtures):
    d = fixtures(case)
    fx = read_fixture(d)
    ck = load_checkpoint(os.path.join(d, "checkpoint"))
    net = ck.net.train()
    for k in (0, 1):
        net.zero_grad()
        out = net(**sample_inputs(fx, k))
        epoch = int(fx[f"t{k}.epoch"][0])
        total, parts = sample_loss(ck.cfg, out, 0, train_sample(fx, k), epoch)
        total.backward()
        want = fx[f"t{k}.loss"]
        scale = abs(float(want[0]))
        for j, name in enumerate(LOSS_NAMES):
            a, r = errors(parts[name], want[j])
            record(case, f"loss{k}.{name}", a, r)
            # Every term within 1e-5 of the total loss. (A term on its own can be less exact: the
            # KL term is a difference of two f32 sums of ~5 that cancel to ~0.1, whose rounding in
            # bipose is ~1e-5 absolute.)
            assert a <= LOSS_TOL * scale, (k, name, parts[name], float(want[j]))
        worst = (0.0, 0.0, "")
        for name, p in net.named_parameters():
            key = f"t{k}.grad.{name}"
            g = p.grad.numpy() if p.grad is not None else np.zeros(p.shape, np.float32)
            ref = fx.get(key, np.zeros(p.shape, np.float32))
            a, r = errors(g, ref)
            if np.abs(ref).max() == 0:
                assert a <= 1e-12, name
                continue
            if r > worst[1]:
                worst = (a, r, name)
            assert r <= GRAD_TOL, (k, name, a, r)
        record(case, f"grad{k}", worst[0], worst[1])


@pytest.mark.parametrize("case", ["tiny", "synth-lmo", "synth-lmo-last"])
def test_adam_update_equals_bipose(case, fixtures):
    d = fixtures(case)
    fx = read_fixture(d)
    ck = load_checkpoint(os.path.join(d, "checkpoint"))
    net = ck.net
    lr = float(fx["adam.lr"][0])
    states = [("adam.after.", None)]
    src = CASES[case][CASES[case].index("--checkpoint") + 1] if isinstance(CASES[case], list) and "--checkpoint" in CASES[case] else None
    if src and os.path.exists(os.path.join(src, "optimizer.safetensors")):
        states.append(("adam_resume.after.", os.path.join(src, "optimizer.safetensors")))
    init = {n: p.detach().clone() for n, p in net.named_parameters()}
    for prefix, opt_file in states:
        with torch.no_grad():
            for n, p in net.named_parameters():
                p.copy_(init[n])
        adam = Adam(net.named_parameters(), lr=lr)
        if opt_file:
            adam.load_bipose_state(opt_file)
        for n, p in net.named_parameters():
            g = [fx[f"t{k}.grad.{n}"] for k in (0, 1) if f"t{k}.grad.{n}" in fx]
            p.grad = torch.from_numpy(g[0] + g[1] if len(g) == 2 else g[0]) if g else None
        adam.step(lr=lr)
        for n, p in net.named_parameters():
            ref = fx[prefix + n]
            assert np.array_equal(p.detach().numpy(), ref), (prefix, n, errors(p.detach().numpy(), ref))
        record(case, prefix + "max_abs_diff", 0.0, 0.0)
