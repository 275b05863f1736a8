"""Networks of DPCN: the intention network (appendix A) and PNSE (appendices B-C).

This package module stays free of torch, so that commands which never touch a torch
network (the native planner, `dpcn solve --engine native`) do not pay torch's import:
about 0.5 GB of resident memory and seconds of start-up.
"""


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used: unreadable, truncated, of another kind, or
    missing a key; the message names the file."""


__all__ = ["CheckpointError"]
