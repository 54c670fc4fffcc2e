"""`python -m bipose_torch.export_onnx --checkpoint DIR --out model.onnx`: the network's forward as
ONNX (opset 17).

Inputs (batch dimension `batch` dynamic; N and S fixed by the config):
`rgb [B, 3, S, S]` f32, `points`, `normals [B, N, 3]` f32, `choose [B, N]` int64,
`model_points`, `model_normals`, `model_colors [B, N, 3]` f32, `cls [B]` int64 (the class index,
the object's position in the config's `object_ids`).

Outputs: `s2m_xyz`, `s2m_nrm [B, N, 3]`, `quat [B, N, 4]`, `rot [B, N, 3, 3]`, `trans [B, N, 3]`,
`m2s_xyz`, `m2s_nrm [B, N, 3]` and, with attention, `attention`, `attention_logits [B, N, N]`.
The invariant PSN descriptors (when the config uses them) are computed inside the graph.
"""

from __future__ import annotations

import argparse
import sys

import torch

from .checkpoint import load_checkpoint
from .network import BiPoseNet

INPUT_NAMES = ["rgb", "points", "normals", "choose", "model_points", "model_normals", "model_colors", "cls"]


def example_inputs(cfg: dict, batch: int = 1):
    n, s = cfg["n_points"], cfg["crop_size"]
    g = torch.Generator().manual_seed(0)
    pts = torch.randn(batch, n, 3, generator=g) * 0.03
    nrm = torch.nn.functional.normalize(torch.randn(batch, n, 3, generator=g), dim=-1)
    return (
        torch.rand(batch, 3, s, s, generator=g),
        pts,
        nrm,
        torch.randint(0, s * s, (batch, n), generator=g),
        pts.clone(),
        nrm.clone(),
        torch.rand(batch, n, 3, generator=g),
        torch.zeros(batch, dtype=torch.long),
    )


class _Wrapped(torch.nn.Module):
    """The network with its outputs as a tuple in :meth:`BiPoseNet.output_names` order."""

    def __init__(self, net: BiPoseNet):
        super().__init__()
        self.net = net
        self.names = BiPoseNet.output_names(net.cfg)

    def forward(self, *args):
        out = self.net(*args)
        return tuple(out[n] for n in self.names)


def export(net: BiPoseNet, out: str, opset: int = 17) -> list:
    """Writes `out`; returns the output names."""
    w = _Wrapped(net.eval())
    args = example_inputs(net.cfg, batch=2)
    dyn = {n: {0: "batch"} for n in INPUT_NAMES + w.names}
    with torch.no_grad():
        torch.onnx.export(
            w, args, out, input_names=INPUT_NAMES, output_names=w.names, dynamic_axes=dyn,
            opset_version=opset, do_constant_folding=True,
        )
    return w.names


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bipose_torch.export_onnx", description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", required=True, help="a bipose checkpoint folder (config.json, weights.safetensors)")
    ap.add_argument("--out", required=True, help="the .onnx file to write")
    ap.add_argument("--opset", type=int, default=17)
    ap.add_argument("--check", action="store_true", help="run onnx.checker on the result")
    a = ap.parse_args(argv)
    ck = load_checkpoint(a.checkpoint)
    names = export(ck.net, a.out, a.opset)
    if a.check:
        import onnx

        onnx.checker.check_model(onnx.load(a.out))
    print(f"wrote {a.out}: inputs {', '.join(INPUT_NAMES)}; outputs {', '.join(names)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
