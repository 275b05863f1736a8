"""What both networks' checkpoints share: the versions they record, atomic saving, and
safe reading.

Reading never unpickles arbitrary objects: ``torch.load(weights_only=True)`` accepts
only tensors, dicts, lists, tuples, strings and numbers, so a crafted ``.pt`` cannot run
code. The dict is then checked against the kind's schema; every problem (unreadable,
truncated, wrong kind, missing or mistyped key) is a ``CheckpointError`` naming the file.
"""

from __future__ import annotations

import errno
import io
import platform

import torch
from torch.torch_version import TorchVersion

from dpcn.atomic import write_with
from dpcn.nets import CheckpointError  # declared without torch, for the CLI's handler

__all__ = ["CheckpointError", "build_config", "load_weights", "read", "save", "versions"]


def versions() -> dict[str, str]:
    import dpcn

    return {
        "dpcn": dpcn.__version__,
        "torch": str(torch.__version__),
        "python": platform.python_version(),
    }


def save(obj: dict, path) -> None:
    """torch.save ``obj`` atomically: a failed write never leaves a truncated file under
    ``path`` for ``--resume`` to trip on.

    The checkpoint is serialized in memory first (a few MB) and then written as bytes,
    so a full disk or the file-size limit raises an OSError naming the path and the
    cause (torch's own writer reports them as an opaque RuntimeError)."""
    buf = io.BytesIO()
    torch.save(obj, buf)
    try:
        write_with(path, lambda fh: fh.write(buf.getbuffer()))
    except OSError as e:
        why = {
            errno.ENOSPC: "the disk is full",
            errno.EFBIG: "the file would pass the file-size limit (ulimit -f)",
            errno.EDQUOT: "the disk quota is used up",
        }.get(e.errno or 0, e.strerror or type(e).__name__)
        raise OSError(
            e.errno, f"cannot write the checkpoint ({why}, {buf.tell()} bytes)", str(path)
        ) from e


def read(path, fmt: str, what: str, schema: dict[str, type | tuple[type, ...]]) -> dict:
    """Load `path` safely, check its format tag and that each key of `schema` holds a
    value of the given type(s); `what` names the kind in messages."""
    try:
        # Older files recorded torch.__version__ itself: a str subclass, safe to allow.
        with torch.serialization.safe_globals([TorchVersion]):
            ck = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except Exception as e:  # torch raises many types for a bad, truncated or unsafe file
        raise CheckpointError(
            f"{path}: not a readable checkpoint ({what}): the file is truncated, corrupt, "
            f"or holds objects other than tensors, dicts, lists, strings and numbers "
            f"({_reason(e)})"
        ) from e
    if not isinstance(ck, dict) or ck.get("format") != fmt:
        got = ck.get("format") if isinstance(ck, dict) else type(ck).__name__
        raise CheckpointError(f"{path}: format {got!r} is not {what} ({fmt!r})")
    for key, kind in schema.items():
        if key not in ck:
            raise CheckpointError(f"{path}: {what} without the key {key!r}")
        if not isinstance(ck[key], kind):
            raise CheckpointError(
                f"{path}: key {key!r} holds a {type(ck[key]).__name__}, expected {kind}"
            )
    state = ck.get("state_dict")
    if isinstance(state, dict):
        for name, t in state.items():
            if not isinstance(t, torch.Tensor):
                raise CheckpointError(f"{path}: state_dict[{name!r}] is not a tensor")
            # A NaN weight would surface as NaN probabilities far from its cause.
            if t.is_floating_point() and not bool(torch.isfinite(t).all()):
                raise CheckpointError(
                    f"{path}: state_dict[{name!r}] holds NaN or infinite values: weights "
                    "must be finite"
                )
    return ck


def _reason(e: Exception) -> str:
    """The useful line of a torch.load error: the unpickler's own reason when there is
    one (torch's advice to retry with weights_only=False is exactly what not to do)."""
    lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
    for ln in lines:
        if ln.startswith("WeightsUnpickler error:"):
            return ln
    return lines[0] if lines and "weights_only" not in lines[0] else type(e).__name__


def load_weights(net: torch.nn.Module, ck: dict, path, mismatch: str) -> None:
    """Load `ck["state_dict"]` into `net`; `mismatch` says what they failed to match."""
    try:
        net.load_state_dict(ck["state_dict"])
    except RuntimeError as e:
        raise CheckpointError(f"{path}: weights do not match {mismatch}: {e}") from e
    net.eval()


def build_config(cls, d: dict, path, what: str):
    """``cls(**d)`` with a CheckpointError instead of a TypeError for a bad config."""
    try:
        return cls(**d)
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{path}: bad {what} config: {e}") from e
