"""What both networks' checkpoints share: the versions they record, and reading a file
with a clear error when it is unreadable or of another format."""

from __future__ import annotations

import platform

import torch


def versions() -> dict[str, str]:
    import dpcn

    return {
        "dpcn": dpcn.__version__,
        "torch": torch.__version__,
        "python": platform.python_version(),
    }


def read(path, fmt: str, what: str) -> dict:
    """torch.load `path` and check its format tag; `what` names the kind in messages."""
    try:
        ck = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:  # torch raises many types for a bad file
        raise ValueError(f"{path}: not a readable checkpoint ({e})") from e
    if not isinstance(ck, dict) or ck.get("format") != fmt:
        got = ck.get("format") if isinstance(ck, dict) else type(ck).__name__
        raise ValueError(f"{path}: format {got!r} is not {what} ({fmt!r})")
    return ck


def load_weights(net: torch.nn.Module, ck: dict, path, mismatch: str) -> None:
    """Load `ck["state_dict"]` into `net`; `mismatch` says what they failed to match."""
    try:
        net.load_state_dict(ck["state_dict"])
    except RuntimeError as e:
        raise ValueError(f"{path}: weights do not match {mismatch}: {e}") from e
    net.eval()
