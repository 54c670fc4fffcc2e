"""The bipose network in PyTorch.

The modules mirror the Rust crates (`crates/model`, `crates/nn`, `crates/attention`) parameter
for parameter, under the same names and layouts, so a bipose checkpoint folder
(`config.json`, `weights.safetensors`, `objects.json`, `state.json`, `optimizer.safetensors`)
loads with `load_state_dict(strict=True)` and a checkpoint written here loads in `bipose eval` /
`bipose infer`.

- :mod:`bipose_torch.config`: the model config (`config.json`, the presets).
- :mod:`bipose_torch.network`: :class:`BiPoseNet` and its layers.
- :mod:`bipose_torch.losses`, :mod:`bipose_torch.targets`: the training losses and targets.
- :mod:`bipose_torch.optim`: Adam with bipose's exact update and state format.
- :mod:`bipose_torch.checkpoint`: checkpoint folders.
- :mod:`bipose_torch.export_onnx`, :mod:`bipose_torch.train`: command-line entry points.
"""

from .config import load_config, preset
from .network import BiPoseNet
from .checkpoint import load_checkpoint, save_checkpoint

__all__ = ["BiPoseNet", "load_config", "preset", "load_checkpoint", "save_checkpoint"]
__version__ = "0.1.0"
