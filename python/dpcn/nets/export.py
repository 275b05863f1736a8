"""Weights for the native (Rust) planner: a checkpoint's tensors as a ``.safetensors``
file whose metadata says what network it is (``kind``) and its sizes (``config``, JSON).

The safetensors format is simple (8-byte little-endian header size, a JSON header of
names, dtypes, shapes and byte offsets, then the raw data), so it is written here
directly rather than through another dependency; the Rust side reads it with the
``safetensors`` crate.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from dpcn.atomic import atomic_open

KINDS = ("intention", "pnse")


def write_safetensors(path, tensors: dict[str, torch.Tensor], metadata: dict[str, str]) -> None:
    """Write f32 tensors atomically (temp file + rename: a failed write never leaves a
    truncated file under the final name)."""
    header: dict = {"__metadata__": metadata}
    blobs, offset = [], 0
    for name in sorted(tensors):
        arr = tensors[name].detach().to(torch.float32).contiguous().numpy()
        data = arr.astype("<f4").tobytes()
        header[name] = {
            "dtype": "F32",
            "shape": list(arr.shape),
            "data_offsets": [offset, offset + len(data)],
        }
        blobs.append(data)
        offset += len(data)
    head = json.dumps(header, separators=(",", ":")).encode()
    head += b" " * (-len(head) % 8)  # the format recommends 8-byte alignment of the data
    with atomic_open(path, "wb") as f:
        f.write(np.uint64(len(head)).astype("<u8").tobytes())
        f.write(head)
        for b in blobs:
            f.write(b)


def export_weights(checkpoint, out) -> str:
    """Write the network of ``checkpoint`` (intention or PNSE) to ``out``; returns the
    kind. The native planner reads the intention network's ``small`` size only."""
    from dpcn.nets import intention, pnse

    try:
        net, _ = intention.load_checkpoint(checkpoint)
        kind, config = "intention", asdict(net.cfg)
    except ValueError as not_intention:
        try:
            net, _ = pnse.load_checkpoint(checkpoint)
            kind, config = "pnse", asdict(net.cfg)
        except ValueError:
            raise not_intention from None
    config["conv"] = list(config.get("conv", ())) if kind == "intention" else None
    meta = {"kind": kind, "config": json.dumps(config), "source": Path(checkpoint).name}
    write_safetensors(out, dict(net.state_dict()), meta)
    return kind
