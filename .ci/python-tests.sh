#!/usr/bin/env bash
# The PyTorch port's tests (python/tests): parity of python/bipose_torch with the Rust network
# (weights round trip, forward, one training step, Adam, ONNX through onnxruntime, DDP).
# Installs Debian's PyTorch under /usr/bin/python3 when it is missing; onnxruntime comes from PyPI
# (the ONNX test skips, saying so, when it cannot be installed).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=/usr/bin/python3
if ! "$PY" -c 'import torch, numpy, pytest, onnx' 2>/dev/null; then
    apt-get update
    apt-get install -y python3-torch python3-onnx python3-pytest python3-numpy
fi
if ! "$PY" -c 'import onnxruntime' 2>/dev/null; then
    "$PY" -m pip install onnxruntime 2>/dev/null \
        || "$PY" -m pip install --break-system-packages onnxruntime \
        || echo "onnxruntime could not be installed: the ONNX parity test will skip"
fi
# The Rust side of the fixtures.
cargo build --release -p bipose-model --example export_parity
# The A5 test (export-samples → PyTorch → bipose eval) runs the CLI.
cargo build --release -p bipose
BIPOSE_EXPORT_PARITY="$(cd "${CARGO_TARGET_DIR:-target}" && pwd)/release/examples/export_parity"
export BIPOSE_EXPORT_PARITY
"$PY" -m pytest python/tests -q
