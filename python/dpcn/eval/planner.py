"""The planner of a run, assembled from its options: `RunOptions`, the policies, the
native engine and the shields.

Which combinations can run is the core's `PlannerSpec` check (`RunOptions.spec`); this
module adds what only Python knows: checkpoint files, exported weights, and which
policies the torch step loop runs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dpcn import _core
from dpcn.argtypes import THREADS_DEFAULT
from dpcn.eval import EvalError

#: The core's defaults of the planner's fields (one default per option, everywhere).
PLANNER_DEFAULTS: dict[str, Any] = dict(_core.PLANNER_DEFAULTS)
#: The planner's fields (the core's, in its order): `RunOptions` has each, the result's
#: `planner` object and the `--resume` keys are made of them.
PLANNER_FIELDS: tuple[str, ...] = tuple(PLANNER_DEFAULTS)
CHECKPOINT_PREFIX = "checkpoint:"  # checkpoint:PATH: an intention network you trained


@dataclass(frozen=True)
class RunOptions:
    """One run's options: the planner's fields (defaults from the core), then the
    batch's. `winner=None` takes the core's default for the policy (pnse for the
    intention network, max-id otherwise)."""

    suite: str
    seed: int = 0
    policy: str = "greedy"
    winner: str | None = None
    mode: str = "test"
    threads: int = THREADS_DEFAULT  # 0: one per core
    envs: int = 16  # lockstep envs per setting (capped at the instance count)
    sample: bool = PLANNER_DEFAULTS["sample"]
    fov: int = 3
    lifelong: bool = False
    """lifelong MAPF: `learned` names the shipped lifelong network"""
    maps: str | None = None
    pnse: str | None = None  # PNSE checkpoint (None: the shipped one)
    engine: str = PLANNER_DEFAULTS["engine"]
    lacam_seconds: float = PLANNER_DEFAULTS["lacam_seconds"]
    lacam_nodes: int = PLANNER_DEFAULTS["lacam_nodes"]
    lacam_refine: bool = PLANNER_DEFAULTS["lacam_refine"]
    lacam_swap: bool = PLANNER_DEFAULTS["lacam_swap"]
    lacam_scatter: bool = PLANNER_DEFAULTS["lacam_scatter"]
    lacam_pibt_runs: int = PLANNER_DEFAULTS["lacam_pibt_runs"]
    lacam_iterative_refinement: bool = PLANNER_DEFAULTS["lacam_iterative_refinement"]
    lacam_refiners: int = PLANNER_DEFAULTS["lacam_refiners"]
    shield: str = PLANNER_DEFAULTS["shield"]
    shield_ties: str = PLANNER_DEFAULTS["shield_ties"]

    def __post_init__(self) -> None:
        if self.winner is None:
            object.__setattr__(self, "winner", _core.default_winner(self.policy))

    def spec(self) -> Any:
        """The core's `PlannerSpec` of these options; an EvalError where it refuses."""
        try:
            return _core.PlannerSpec(**{k: getattr(self, k) for k in PLANNER_FIELDS})
        except _core.DpcnError as e:
            raise EvalError(str(e)) from e

    def planner(self) -> dict[str, Any]:
        """The result files' `planner` object: every field, and the planner's name."""
        d = {k: getattr(self, k) for k in PLANNER_FIELDS}
        d["name"] = self.spec().name
        if self.policy == "learned" and self.lifelong:
            from dpcn.checkpoints import INTENTION_LIFELONG, shipped_intention

            if shipped_intention(True) == INTENTION_LIFELONG:
                # the shipped lifelong network, named apart from the one-shot one
                d["name"] = "learned-lifelong" + d["name"][len("learned") :]
        return d

    def config(self) -> dict[str, Any]:
        return asdict(self)


def default_planner(policy: str | None, winner: str | None) -> tuple[str, str]:
    """No planner flags: the full DPCN (shipped intention network + PNSE) where the
    package ships both checkpoints; otherwise the best that ships."""
    from dpcn.checkpoints import INTENTION, PNSE

    if policy is None:
        policy = "learned" if INTENTION.is_file() else "greedy"
    if winner is None:
        winner = _core.default_winner(policy)
        if winner == "pnse" and not PNSE.is_file():
            winner = "max-id"
    return policy, winner


class CorePolicy:
    """A policy the core computes itself (`DPCNEnv.greedy_probs`, `expert_probs`)."""

    net = None  # no hidden states: PNSE cannot read this policy

    def __init__(self, probs: Callable[[], np.ndarray]):
        self.probs = probs

    def act(self, env: Any) -> tuple[np.ndarray, None]:
        return self.probs(), None

    def reset_done(self, dones: np.ndarray) -> None:
        pass


def _lacam(opt: RunOptions, env: Any) -> CorePolicy:
    env.set_lacam(opt.spec())
    return CorePolicy(env.lacam_probs)


def _learned(opt: RunOptions, env: Any) -> Any:
    from dpcn._core import VEC_LEN
    from dpcn.nets.intention import IntentionPolicy, load_checkpoint

    try:
        net, _ = load_checkpoint(
            checkpoint_path(opt.policy, opt.lifelong),
            fov=opt.fov,
            vec_len=VEC_LEN,
            guidance=env.guidance,
        )
    except ValueError as e:
        raise EvalError(str(e)) from e
    return IntentionPolicy(net, env)


#: Every --policy name the step loop runs: (help text, factory (options, env) -> policy).
#: A policy has `act(env) -> (probs [A, 5], extra)` and `reset_done(dones)`, and a `net`
#: with the LSTM hidden states when PNSE may read them. A new policy is one line here.
POLICIES: dict[str, tuple[str, Callable[[RunOptions, Any], Any]]] = {
    "greedy": (
        "the built-in greedy policy on the heuristic channels",
        lambda opt, env: CorePolicy(env.greedy_probs),
    ),
    "expert": (
        "the PIBT expert the intention network imitates (one-hot of its joint move)",
        lambda opt, env: CorePolicy(env.expert_probs),
    ),
    "lacam": (
        "the core's complete LaCAM planner (its plans executed through the same negotiation)",
        _lacam,
    ),
    "learned": (
        "the intention network shipped with the package (the lifelong one in lifelong MAPF)",
        _learned,
    ),
}


def policies_help() -> str:
    return " | ".join([*POLICIES, f"{CHECKPOINT_PREFIX}PATH"])


def policy_kind(policy: str) -> str:
    """The POLICIES key of a --policy value (checkpoint:PATH runs as `learned`)."""
    return "learned" if policy.startswith(CHECKPOINT_PREFIX) else policy


def check_options(opt: RunOptions) -> None:
    """Fail before any work: the core's check of the planner, then the files."""
    p = opt.policy
    if policy_kind(p) not in POLICIES:
        raise EvalError(f"unknown --policy {p!r}; expected {policies_help()}")
    if opt.mode not in _core.MODES:
        raise EvalError(f"unknown --mode {opt.mode!r}; expected {' | '.join(_core.MODES)}")
    spec = opt.spec()
    if policy_kind(p) == "learned":
        checkpoint_path(p, opt.lifelong)  # fails early when the file is missing
    if spec.needs_pnse:
        pnse_path(opt)
    if spec.needs_native:
        native_weights(opt, required=True)
    if opt.envs < 1:
        raise EvalError(f"--envs must be at least 1, got {opt.envs}")
    if opt.threads < 0:
        raise EvalError(f"--threads must be >= 0, got {opt.threads}")


def checkpoint_path(policy: str, lifelong: bool = False) -> str:
    """The intention checkpoint a --policy names: for `learned` the shipped one of the
    setting (one-shot, or lifelong MAPF); `checkpoint:NAME` a shipped network by name
    (`small`, `oneshot`, `lifelong`: `checkpoints.SHIPPED`), else `checkpoint:PATH`."""
    from dpcn.checkpoints import SHIPPED, shipped_intention

    if policy == "learned":
        path = shipped_intention(lifelong)
    else:
        name = policy.split(":", 1)[1]
        path = SHIPPED.get(name, Path(name))
    if not path.is_file():
        raise EvalError(f"--policy {policy}: no checkpoint at {path}")
    return str(path)


def run_guidance(opt: RunOptions) -> str:
    """What the run's observations' heuristic channels are computed on: the intention
    network's own (from its checkpoint's config: the .safetensors metadata beside it, so
    that no torch is needed), the paper's distance for every other policy."""
    if policy_kind(opt.policy) != "learned":
        return "distance"
    return network_guidance(checkpoint_path(opt.policy, opt.lifelong))


def network_guidance(path: str) -> str:
    """The `guidance` an intention checkpoint (.pt or .safetensors) was trained with."""
    import json

    from dpcn.nets.export import safetensors_metadata

    p = Path(path)
    st = p if p.suffix == ".safetensors" else p.with_suffix(".safetensors")
    if st.is_file():
        config = json.loads(safetensors_metadata(st).get("config", "{}"))
    else:
        from dpcn.nets.checkpoint import read
        from dpcn.nets.intention import CHECKPOINT_FORMAT

        config = read(p, CHECKPOINT_FORMAT, "an intention checkpoint", {})["net_config"]
    return str(config.get("guidance", "distance"))


def pnse_path(opt: RunOptions) -> str:
    from dpcn.checkpoints import PNSE

    path = Path(opt.pnse) if opt.pnse else Path(PNSE)
    if not path.is_file():
        flag = "--shield-ties pnse" if opt.shield_ties == "pnse" else "--winner pnse"
        raise EvalError(f"{flag}: no PNSE checkpoint at {path}")
    return str(path)


def native_weights(opt: RunOptions, required: bool = False) -> tuple[str, str | None] | None:
    """The .safetensors files of the native planner for `opt`: beside each checkpoint,
    same stem (`dpcn export-weights` writes them; the shipped ones ship both), each
    recording the SHA-256 of the .pt it came from. None when one is missing or does not
    match its .pt (then `auto` runs torch, with a warning for a mismatch), an EvalError
    when `required`."""
    if policy_kind(opt.policy) != "learned":
        return None
    files = [Path(checkpoint_path(opt.policy, opt.lifelong))]
    if opt.winner == "pnse" or opt.shield_ties == "pnse":
        files.append(Path(pnse_path(opt)))
    found = [f if f.suffix == ".safetensors" else f.with_suffix(".safetensors") for f in files]
    missing = [str(f) for f in found if not f.is_file()]
    if missing:
        if required:
            raise EvalError(
                f"--engine native: no weights at {', '.join(missing)}; write them with "
                "`dpcn export-weights CHECKPOINT.pt CHECKPOINT.safetensors`"
            )
        return None
    from dpcn.nets.export import weights_mismatch

    # A .safetensors named directly is run as given; one found beside a .pt must hold
    # that .pt's network.
    for pt, st in zip(files, found, strict=True):
        why = None if pt == st else weights_mismatch(pt, st)
        if why is None:
            continue
        fix = f"re-export with `dpcn export-weights {pt} {st}`"
        if required:
            # The option that needs the native planner, which cannot fall back to torch.
            flag = (
                "--engine native"
                if opt.engine == "native"
                else "--shield lacam"
                if opt.shield == "lacam"
                else "--shield-ties pnse"
            )
            raise EvalError(f"{flag} runs the native planner: {why}; {fix}")
        _warn_once(f"--engine auto runs torch: {why}; {fix} to run the native planner")
        return None
    return str(found[0]), (str(found[1]) if len(found) > 1 else None)


_WARNED: set[str] = set()


def _warn_once(message: str) -> None:
    import warnings

    if message not in _WARNED:
        _WARNED.add(message)
        warnings.warn(message, WeightsWarning, stacklevel=3)


class WeightsWarning(UserWarning):
    """The .safetensors beside a checkpoint does not match it: torch runs instead."""


def engine_used(opt: RunOptions) -> dict[str, Any]:
    """What runs `opt`, for the result files: `engine_used` (native, torch, or None for
    the built-in policies, which need no network) and `weights`, the SHA-256 of each
    network file behind the run (the checkpoints'; the native planner runs only
    .safetensors that record them), by role (intention, pnse)."""
    from dpcn.nets.export import file_sha256

    if policy_kind(opt.policy) != "learned":
        return {"engine_used": None, "weights": None}
    spec = opt.spec()
    native = opt.engine != "torch" and native_weights(opt, required=spec.needs_native)
    files = {"intention": checkpoint_path(opt.policy, opt.lifelong)}
    if spec.needs_pnse:
        files["pnse"] = pnse_path(opt)
    weights = {
        role: {"file": recorded_path(f), "sha256": file_sha256(f)} for role, f in files.items()
    }
    return {"engine_used": "native" if native else "torch", "weights": weights}


def recorded_path(path: str) -> str:
    """A network file as result files name it: a file shipped inside the package as
    `dpcn/...` (the same on every install), any other as given."""
    import dpcn

    package = Path(dpcn.__file__).resolve().parent
    try:
        return str(Path("dpcn") / Path(path).resolve().relative_to(package))
    except ValueError:
        return str(path)


def make_native(opt: RunOptions) -> Any:
    """A _core.NativePlanner for `opt`, or None where torch runs the policy."""
    if opt.engine == "torch" or policy_kind(opt.policy) != "learned":
        return None
    spec = opt.spec()
    weights = native_weights(opt, required=spec.needs_native)
    if weights is None:
        return None
    try:
        return _core.NativePlanner(spec, weights[0], weights[1])
    except _core.DpcnError as e:
        raise EvalError(str(e)) from e


def make_winner(opt: RunOptions, env: Any, policy: Any) -> Any:
    """The winner rule for negotiate(): a fixed rule's name, or PNSE (argmax)."""
    if opt.winner != "pnse":
        return opt.winner
    from dpcn.nets.pnse import PNSEWinner, load_checkpoint

    if getattr(policy, "net", None) is None:
        raise EvalError(f"--winner pnse needs a policy with hidden states, not {opt.policy}")
    try:
        net, _ = load_checkpoint(pnse_path(opt), hidden_dim=policy.net.cfg.lstm)
    except ValueError as e:
        raise EvalError(str(e)) from e
    return PNSEWinner(net, env, policy)


class NativeRun:
    """The whole timestep in Rust by a `_core.NativePlanner` (intention network and PNSE
    included): `play` calls `env.step_native` in place of policy, intentions and
    negotiation."""

    net = None

    def __init__(self, planner: Any):
        self.planner = planner

    def reset_done(self, dones: np.ndarray) -> None:
        pass  # the planner zeroes the recurrent state of envs that start an episode


class ShieldedPolicy:
    """A torch policy behind a PIBT shield (``--engine torch``; the native planner runs
    its shields itself): its p_i order each agent's PIBT candidates, and the shield's
    collision-free joint move is what the env executes (as one-hot intentions, through
    the same negotiation and metrics)."""

    def __init__(self, inner: Any, shield: str):
        self.inner, self.shield = inner, shield
        self.net = getattr(inner, "net", None)

    def act(self, env: Any) -> tuple[np.ndarray, Any]:
        probs, extra = self.inner.act(env)
        env.shield_probs(self.shield, probs)
        return probs, extra

    def reset_done(self, dones: np.ndarray) -> None:
        self.inner.reset_done(dones)


def make_policy(opt: RunOptions, env: Any) -> Any:
    """The policy `opt.policy` names, over all agents of `env`."""
    return POLICIES[policy_kind(opt.policy)][1](opt, env)


def make_planner(opt: RunOptions, env: Any) -> tuple[Any, Any]:
    """(policy, winner) for `play`: the native planner where `opt.engine` allows it,
    else the policy `opt.policy` names and the winner rule."""
    native = make_native(opt)
    if native is not None:
        return NativeRun(native), opt.winner
    policy = make_policy(opt, env)
    winner = make_winner(opt, env, policy)
    if opt.shield != "none":
        policy = ShieldedPolicy(policy, opt.shield)
    return policy, winner
