"""A2: the forward pass against the Rust forward (every output within 1e-4 relative)."""

import os

import pytest
import torch

from conftest import CASES, errors, num_samples, read_fixture, record, sample_inputs
from bipose_torch import load_checkpoint
from bipose_torch.network import BiPoseNet

TOL = 1e-4


@pytest.mark.parametrize("case", list(CASES))
def test_forward_matches_rust(case, fixtures):
    d = fixtures(case)
    fx = read_fixture(d)
    net = load_checkpoint(os.path.join(d, "checkpoint")).net.eval()
    names = BiPoseNet.output_names(net.cfg)
    worst = {}
    for k in range(num_samples(fx)):
        with torch.no_grad():
            out = net(**sample_inputs(fx, k))
        assert sorted(out) == sorted(names)
        for n in names:
            a, r = errors(out[n][0].numpy(), fx[f"s{k}.out.{n}"])
            wa, wr = worst.get(n, (0.0, 0.0))
            worst[n] = (max(wa, a), max(wr, r))
        if net.invariant:
            from bipose_torch.geometry import cloud_diameter, invariant_features

            i = sample_inputs(fx, k)
            s = cloud_diameter(i["model_points"])
            a, r = errors(invariant_features(i["model_points"], i["model_normals"], s)[0].numpy(), fx[f"s{k}.out.psn_in_model"])
            worst["psn_in_model"] = max(worst.get("psn_in_model", (0, 0)), (a, r))
            a, r = errors(invariant_features(i["points"], i["normals"], s)[0].numpy(), fx[f"s{k}.out.psn_in_scene"])
            worst["psn_in_scene"] = max(worst.get("psn_in_scene", (0, 0)), (a, r))
    for n, (a, r) in worst.items():
        record(case, "forward." + n, a, r)
    bad = {n: v for n, v in worst.items() if v[1] > TOL}
    assert not bad, bad


def test_batched_forward_equals_per_sample(fixtures):
    d = fixtures("synth-lmo")
    fx = read_fixture(d)
    net = load_checkpoint(os.path.join(d, "checkpoint")).net.eval()
    ins = [sample_inputs(fx, k) for k in range(num_samples(fx))]
    batch = {k: torch.cat([i[k] for i in ins]) for k in ins[0]}
    with torch.no_grad():
        out = net(**batch)
        for k, i in enumerate(ins):
            one = net(**i)
            for n, v in one.items():
                assert errors(out[n][k].numpy(), v[0].numpy())[1] < 1e-5, n
