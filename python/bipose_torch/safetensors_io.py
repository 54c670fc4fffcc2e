"""Safetensors files without the `safetensors` package, byte-compatible with bipose's writer.

bipose writes every tensor as little-endian F32, the data in name order, and the JSON header
with sorted keys, compact, padded with spaces to a multiple of 8 bytes
(`crates/tensor/src/safetensors_io.rs`). :func:`serialize` does the same, so equal tensors and
metadata give equal files.
"""

from __future__ import annotations

import json
import os
import struct
import tempfile
from typing import Dict, Mapping, Optional, Tuple

import numpy as np

_DTYPES = {
    "F32": np.dtype("<f4"),
    "F64": np.dtype("<f8"),
    "F16": np.dtype("<f2"),
    "I64": np.dtype("<i8"),
    "I32": np.dtype("<i4"),
    "I16": np.dtype("<i2"),
    "I8": np.dtype("i1"),
    "U8": np.dtype("u1"),
    "BOOL": np.dtype("?"),
}
_CODES = {np.dtype(v.kind + str(v.itemsize)) if v.kind != "b" else v: k for k, v in _DTYPES.items()}


def _as_numpy(a) -> np.ndarray:
    if hasattr(a, "detach"):  # torch.Tensor
        a = a.detach().cpu().contiguous().numpy()
    return np.ascontiguousarray(a)


def read(path: str) -> Tuple[Dict[str, np.ndarray], Dict[str, str]]:
    """Every tensor of a safetensors file (numpy, copied) and the header's metadata."""
    with open(path, "rb") as f:
        data = f.read()
    return parse(data, path)


def parse(data: bytes, what: str = "<bytes>") -> Tuple[Dict[str, np.ndarray], Dict[str, str]]:
    if len(data) < 8:
        raise ValueError(f"{what}: shorter than a safetensors header")
    (n,) = struct.unpack("<Q", data[:8])
    if 8 + n > len(data):
        raise ValueError(f"{what}: header length {n} beyond the file")
    header = json.loads(data[8 : 8 + n].decode("utf-8"))
    meta = header.pop("__metadata__", None) or {}
    body = memoryview(data)[8 + n :]
    out = {}
    for name, info in header.items():
        dt = _DTYPES.get(info["dtype"])
        if dt is None:
            raise ValueError(f"{what}: tensor {name}: unsupported dtype {info['dtype']}")
        s, e = info["data_offsets"]
        shape = [int(x) for x in info["shape"]]
        out[name] = np.frombuffer(body[s:e], dtype=dt).reshape(shape).copy()
    return out, dict(meta)


def serialize(tensors: Mapping[str, object], metadata: Optional[Mapping[str, str]] = None) -> bytes:
    """Safetensors bytes, laid out as bipose lays them out (see the module doc)."""
    header: Dict[str, object] = {}
    if metadata:
        header["__metadata__"] = {str(k): str(v) for k, v in metadata.items()}
    chunks = []
    off = 0
    for name in sorted(tensors):
        a = _as_numpy(tensors[name])
        code = _CODES.get(np.dtype(a.dtype.kind + str(a.dtype.itemsize)) if a.dtype.kind != "b" else np.dtype("?"))
        if code is None:
            raise ValueError(f"tensor {name}: unsupported dtype {a.dtype}")
        b = a.astype(_DTYPES[code], copy=False).tobytes()
        header[name] = {"data_offsets": [off, off + len(b)], "dtype": code, "shape": list(a.shape)}
        chunks.append(b)
        off += len(b)
    h = json.dumps(header, separators=(",", ":"), sort_keys=True, ensure_ascii=False).encode("utf-8")
    h += b" " * ((-len(h)) % 8)
    return struct.pack("<Q", len(h)) + h + b"".join(chunks)


def write_atomic(path: str, data: bytes) -> None:
    """Writes `data` to a temporary file beside `path`, syncs it, renames it over `path`."""
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=os.path.basename(path) + ".", suffix=".tmp", dir=d)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save(path: str, tensors: Mapping[str, object], metadata: Optional[Mapping[str, str]] = None) -> None:
    write_atomic(path, serialize(tensors, metadata))
