"""Weights for the native (Rust) planner: a checkpoint's tensors as a ``.safetensors``
file whose metadata says what network it is (``kind``) and its sizes (``config``, JSON).

The safetensors format is simple (8-byte little-endian header size, a JSON header of
names, dtypes, shapes and byte offsets, then the raw data), so it is written here
directly rather than through another dependency; the Rust side reads it with the
``safetensors`` crate.

Each exported file records ``source_sha256``, the SHA-256 of the bytes of the ``.pt`` it
was written from, and ``data_sha256``, that of its own tensor data. ``--engine auto``
runs a checkpoint's ``.safetensors`` only while the first matches the ``.pt`` beside it
and the second the file's data (`weights_mismatch`), so a stale file (the checkpoint
retrained since) or an edited one (tensors rewritten, the metadata kept) never runs
silently in the checkpoint's name. The hashes guard against mistakes, not forgery: a
file rewritten with both hashes updated passes.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from dataclasses import asdict
from pathlib import Path
from typing import Any

from dpcn.atomic import atomic_open
from dpcn.nets import CheckpointError

KINDS = ("intention", "pnse")
#: The metadata keys of the source checkpoint's hash and of the file's tensor data hash.
SOURCE_HASH = "source_sha256"
DATA_HASH = "data_sha256"
#: A safetensors header larger than this is refused unread (ours are a few kB).
MAX_HEADER_BYTES = 100_000_000


def file_sha256(path) -> str:
    """Hex SHA-256 of the bytes of `path`."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def safetensors_metadata(path) -> dict[str, str]:
    """The ``__metadata__`` of a ``.safetensors`` file (string keys and values), read
    from its header alone; a file that is not one raises CheckpointError naming it."""
    return _header(path)[0]


def safetensors_data_sha256(path) -> str:
    """Hex SHA-256 of the tensor data of a ``.safetensors`` file (all bytes after its
    header)."""
    offset = _header(path)[1]
    h = hashlib.sha256()
    with open(path, "rb") as f:
        f.seek(offset)
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _header(path) -> tuple[dict[str, str], int]:
    """(metadata, offset of the tensor data) of a ``.safetensors`` file."""
    from dpcn.eval.results import parse_json_bounded

    with open(path, "rb") as f:
        size = f.read(8)
        if len(size) < 8:
            raise CheckpointError(f"{path}: not a safetensors file (shorter than 8 bytes)")
        n = int.from_bytes(size, "little")
        if n > MAX_HEADER_BYTES:
            raise CheckpointError(f"{path}: not a safetensors file (header of {n} bytes)")
        head = f.read(n)
    if len(head) < n:
        raise CheckpointError(f"{path}: not a safetensors file (header cut at {len(head)} bytes)")
    try:
        header = parse_json_bounded(head.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        raise CheckpointError(f"{path}: not a safetensors file (header: {e})") from None
    meta = header.get("__metadata__", {}) if isinstance(header, dict) else None
    if not isinstance(meta, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in meta.items()
    ):
        raise CheckpointError(f"{path}: not a safetensors file (bad __metadata__)")
    return meta, 8 + n


def weights_mismatch(checkpoint, weights) -> str | None:
    """Why the ``.safetensors`` `weights` may not hold the network of the ``.pt``
    `checkpoint` (None when its recorded source hash is the checkpoint's)."""
    st = os.stat(weights)
    pt = os.stat(checkpoint)
    return _mismatch(str(checkpoint), str(weights), (pt.st_size, pt.st_mtime_ns, st.st_mtime_ns))


@functools.lru_cache(maxsize=64)
def _mismatch(checkpoint: str, weights: str, _stamp: Any) -> str | None:
    # Cached by the files' sizes and times: a run checks each pair once, however many
    # settings ask.
    meta = safetensors_metadata(weights)
    recorded, data = meta.get(SOURCE_HASH), meta.get(DATA_HASH)
    if recorded is None or data is None:
        return (
            f"{weights} records no {SOURCE_HASH}/{DATA_HASH} (written before `dpcn "
            f"export-weights` recorded them), so it cannot be matched to {checkpoint}"
        )
    if safetensors_data_sha256(weights) != data:
        return (
            f"{weights}: its tensors are not the ones it was exported with ({DATA_HASH} "
            "differs: the file was edited)"
        )
    actual = file_sha256(checkpoint)
    if recorded != actual:
        return (
            f"{weights} was exported from a checkpoint with sha256 {recorded[:16]}..., "
            f"but {checkpoint} has sha256 {actual[:16]}... (stale or foreign weights)"
        )
    return None


def write_safetensors(path, tensors: dict[str, Any], metadata: dict[str, str]) -> None:
    """Write f32 tensors atomically (temp file + rename: a failed write never leaves a
    truncated file under the final name). The metadata gets the SHA-256 of the tensor
    data (``data_sha256``)."""
    import numpy as np
    import torch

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
    digest = hashlib.sha256()
    for b in blobs:
        digest.update(b)
    header["__metadata__"] = {**metadata, DATA_HASH: digest.hexdigest()}
    head = json.dumps(header, separators=(",", ":")).encode()
    head += b" " * (-len(head) % 8)  # the format recommends 8-byte alignment of the data
    with atomic_open(path, "wb") as f:
        f.write(np.uint64(len(head)).astype("<u8").tobytes())
        f.write(head)
        for b in blobs:
            f.write(b)


def export_weights(checkpoint, out) -> str:
    """Write the network of ``checkpoint`` (intention or PNSE) to ``out``; returns the
    kind. The native planner reads the intention network's ``small`` size only. The
    metadata records the SHA-256 of the checkpoint's bytes (``source_sha256``)."""
    from dpcn.nets import intention, pnse

    source_hash = file_sha256(checkpoint)  # of the bytes read next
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
    meta = {
        "kind": kind,
        "config": json.dumps(config),
        "source": Path(checkpoint).name,
        SOURCE_HASH: source_hash,
    }
    write_safetensors(out, dict(net.state_dict()), meta)
    return kind
