"""dpcn: DPCN multi-agent path finding (decentralized planning, centralized negotiation).

The engine is Rust (``dpcn._core``, private); this package is its Python face:
:class:`DPCNEnv` (batched envs over preallocated NumPy buffers), instance I/O and the
``dpcn`` command line.
"""

from dpcn._core import (
    MAX_SET,
    NUM_ACTIONS,
    OBS_CHANNELS,
    VEC_LEN,
    CallOrderError,
    ConfigError,
    DpcnError,
    InfeasibleError,
    Instance,
    MapFormatError,
    ShapeError,
    Source,
    __version__,
    read_map,
)
from dpcn.env import ConflictSets, DPCNEnv, EnvConfig

__all__ = [
    "MAX_SET",
    "NUM_ACTIONS",
    "OBS_CHANNELS",
    "VEC_LEN",
    "CallOrderError",
    "ConfigError",
    "ConflictSets",
    "DPCNEnv",
    "DpcnError",
    "EnvConfig",
    "InfeasibleError",
    "Instance",
    "MapFormatError",
    "ShapeError",
    "Source",
    "__version__",
    "read_map",
]
