"""A1: weights round trip Rust → PyTorch → Rust, byte for byte."""

import os
import subprocess

import pytest
import torch

from conftest import ROOT
from bipose_torch import load_checkpoint, save_checkpoint
from bipose_torch.checkpoint import OPTIMIZER_FILE, WEIGHTS_FILE, weights_bytes
from bipose_torch.optim import Adam

SHIPPED = [os.path.join(ROOT, "weights", r, k) for r in ("synth-lmo", "synth-lm") for k in ("best", "last")]


def _bytes(path):
    with open(path, "rb") as f:
        return f.read()


@pytest.mark.parametrize("ckpt", SHIPPED, ids=lambda p: "/".join(p.split(os.sep)[-2:]))
def test_shipped_checkpoint_round_trips(ckpt, export_parity, tmp_path):
    ck = load_checkpoint(ckpt)  # strict
    orig = _bytes(os.path.join(ckpt, WEIGHTS_FILE))
    # PyTorch writes the same bytes bipose wrote.
    assert weights_bytes(ck.net, ck.cfg, ck.state) == orig
    adam = None
    if os.path.exists(os.path.join(ckpt, OPTIMIZER_FILE)):
        adam = Adam(ck.net.named_parameters(), lr=1e-3)
        adam.load_bipose_state(os.path.join(ckpt, OPTIMIZER_FILE))
        assert adam.bipose_state_bytes() == _bytes(os.path.join(ckpt, OPTIMIZER_FILE))
    # A checkpoint folder written by PyTorch loads in bipose (names and shapes checked) and bipose
    # writes back the original bytes.
    out = tmp_path / "ckpt"
    save_checkpoint(str(out), ck.net, ck.cfg, ck.objects, ck.state, adam, config_text=ck.config_text)
    back = tmp_path / "back.safetensors"
    subprocess.run([export_parity, "roundtrip", str(out), str(back)], check=True)
    assert _bytes(str(back)) == orig
    if adam is not None:
        assert _bytes(str(back.with_suffix(".optimizer.safetensors"))) == _bytes(os.path.join(ckpt, OPTIMIZER_FILE))


def test_strict_load_names_a_wrong_tensor(tmp_path):
    ck = load_checkpoint(SHIPPED[0])
    sd = ck.net.state_dict()
    sd.pop("head_reg.l4.bias")
    with pytest.raises(RuntimeError, match="head_reg.l4.bias"):
        ck.net.load_state_dict(sd, strict=True)


def test_every_preset_builds_and_round_trips_through_rust(fixtures, export_parity, tmp_path):
    for case in ("tiny", "small", "tiny-gccn-weighted", "tiny-none"):
        d = os.path.join(fixtures(case), "checkpoint")
        ck = load_checkpoint(d)
        orig = _bytes(os.path.join(d, WEIGHTS_FILE))
        assert weights_bytes(ck.net, ck.cfg, ck.state) == orig, case
        # Perturb nothing, change dtype/device paths: a copy through float64 and back is exact.
        for p in ck.net.parameters():
            p.data = p.data.double().float()
        out = tmp_path / case
        save_checkpoint(str(out), ck.net, ck.cfg, ck.objects, None, config_text=ck.config_text)
        back = tmp_path / f"{case}.safetensors"
        subprocess.run([export_parity, "roundtrip", str(out), str(back)], check=True)
        assert _bytes(str(back)) == orig, case
