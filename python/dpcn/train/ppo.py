"""Stage 1: the intention network by PPO with imitation of the PIBT expert.

Read top to bottom like CleanRL's ppo.py: hyperparameters in ``PPOArgs``
(``train/config.py``, so the CLI builds its flags without importing torch), the seeding,
metrics.csv, time budget and checkpoint cadence both trainers share in
``train/common.py``; then the
loop of appendix D.1 / Table D1: 16 envs x 8 agents from the training sampler, the
negotiation in training mode with the max-id winner (losers stay), rewards of Table A1
with blocking. Each iteration is either

* an imitation iteration (probability ``imitation_share``): the env is driven by the
  PIBT expert (or by the policy, labelled by the expert: DAgger) and the loss is the
  cross-entropy of the network's intention logits against the expert's actions (as
  SCRIMP imitates ODrM*); or
* a PPO iteration: roll out ``rollout_steps`` steps with sampled intentions, GAE, then
  ``update_epochs`` epochs of clipped-ratio updates over minibatches of envs.

With ``il_coef`` > 0 a PPO iteration also asks the teacher for its move at every step
and adds ``il_coef`` x that cross-entropy to the PPO loss: fine-tuning with imitation kept
as an auxiliary loss.

The recurrent state (h, c and the previous messages) is replayed in order during
updates, from the state stored at the start of the rollout (CleanRL's ppo_lstm).

Collection runs the student's no-grad forward in Rust by default (``--collect-engine``,
``train/student.py``), its weights copied from torch after every update; torch
does the updates.

Under ``torchrun --nproc_per_node N`` each rank collects from its own envs (seeds apart,
``train/distributed.py``) and DDP averages the gradients; rank 0 logs and checkpoints,
and ``agent_steps`` counts the experience of all ranks.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from dpcn.env import DPCNEnv, EnvConfig
from dpcn.nets.intention import (
    SIZES,
    AgentLayout,
    IntentionNet,
    count_parameters,
    load_checkpoint,
    save_checkpoint,
)
from dpcn.train import distributed
from dpcn.train.common import (
    Clock,
    MetricsLog,
    checkpoint_due,
    elapsed_of,
    run_dir,
    seed_everything,
    stop_requested,
    torch_device,
)
from dpcn.train.config import ArgsError, PPOArgs
from dpcn.train.student import ENGINES, State, Student, make_student


def env_sources(args: PPOArgs) -> list[tuple[str, int]]:
    """(source spec, team size) of each env under --map-mix and --agent-ladder."""
    ladder = [int(a) for a in args.agent_ladder.split(",")] if args.agent_ladder else [args.agents]
    mix = args.map_mix.split(",") if args.map_mix else [args.map]
    return [(mix[(e // len(ladder)) % len(mix)], ladder[e % len(ladder)]) for e in range(args.envs)]


def make_env(args: PPOArgs) -> DPCNEnv:
    cfg = EnvConfig(
        map=args.map,
        agents=args.agents,
        envs=args.envs,
        max_steps=args.episode_steps,
        mode="train",
        blocking=args.blocking,
        threads=args.threads,
        seed=args.seed,
        lifelong=args.lifelong,
        guidance=args.guidance,
    )
    if not args.agent_ladder and not args.map_mix:
        return DPCNEnv(cfg)
    from dpcn._core import Source

    sources = [Source.parse(spec, agents) for spec, agents in env_sources(args)]
    return DPCNEnv(cfg, sources=sources)


def set_teacher(env: DPCNEnv, args: PPOArgs) -> None:
    if args.teacher == "lacam":
        env._world.set_teacher_budget(args.teacher_nodes, 0.0)


def check_args(args: PPOArgs) -> None:
    if args.imitation_drive not in ("expert", "policy", "mixed"):
        raise ArgsError(
            f"--imitation-drive {args.imitation_drive!r}: expected expert, policy or mixed"
        )
    if args.collect_engine not in ENGINES:
        raise ArgsError(
            f"--collect-engine {args.collect_engine!r}: expected one of {', '.join(ENGINES)}"
        )
    if not 0.0 <= args.dagger_share <= 1.0:
        raise ArgsError(f"--dagger-share {args.dagger_share}: expected a share in [0, 1]")
    if args.lifelong and args.teacher == "lacam":
        raise ArgsError(
            "--lifelong with --teacher lacam: LaCAM plans one-shot, to goals fixed for the "
            "episode; use --teacher pibt (PIBT is lifelong)"
        )


@dataclass
class Rollout:
    """One iteration's experience, [S, A, ...] per timestep and agent, allocated once."""

    obs: torch.Tensor
    vec: torch.Tensor
    actions: torch.Tensor
    logprobs: torch.Tensor
    rewards: torch.Tensor
    starts: torch.Tensor
    """1 where the agent's episode starts at this step"""
    values: torch.Tensor
    expert: torch.Tensor
    """the teacher's action (labelled iterations)"""
    stored: list[torch.Tensor]
    """(h, c, m) before each step's forward pass: replay windows start from these"""

    @staticmethod
    def allocate(steps: int, env: DPCNEnv, net: IntentionNet) -> Rollout:
        S, A, z = steps, env.num_agents, torch.zeros
        return Rollout(
            obs=z((S, *env.obs.shape)),
            vec=z((S, *env.vec.shape)),
            actions=z((S, A), dtype=torch.long),
            logprobs=z((S, A)),
            rewards=z((S, A)),
            starts=z((S, A)),
            values=z((S, A)),
            expert=z((S, A), dtype=torch.long),
            stored=[z((S, A, d)) for d in (net.cfg.lstm, net.cfg.lstm, net.cfg.msg_dim)],
        )

    def to(self, device: torch.device) -> Rollout:
        """The rollout on the update's device (itself, not a copy, on the CPU)."""
        moved = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            moved[f.name] = [t.to(device) for t in v] if isinstance(v, list) else v.to(device)
        return Rollout(**moved)


def collect(
    env: DPCNEnv,
    student: Student,
    ro: Rollout,
    state: State,
    next_start: torch.Tensor,
    *,
    imitate: bool,
    teacher_drives: bool,
    labelled: bool,
    teacher: str,
    gen: torch.Generator,
) -> tuple[State, torch.Tensor, list[dict]]:
    """Roll out len(ro.obs) steps into ``ro``; returns the recurrent state, the episode
    starts of the next step and the finished episodes."""
    eye = torch.eye(5)
    env_of_agent = torch.from_numpy(env.env_of_agent.astype(np.int64))
    episodes: list[dict] = []
    for t in range(ro.obs.shape[0]):
        ro.obs[t].copy_(env.obs_t)
        ro.vec[t].copy_(env.vec_t)
        ro.starts[t] = next_start
        keep = (1 - next_start)[:, None]
        state = tuple(s * keep for s in state)
        for buf, s in zip(ro.stored, state, strict=True):
            buf[t] = s
        logits, value, state = student(env, state)
        dist = torch.distributions.Categorical(logits=logits)
        if labelled:
            ro.expert[t] = torch.from_numpy(env.teacher_probs(teacher).argmax(1))
        if imitate and teacher_drives:
            action = ro.expert[t]
        else:
            action = torch.multinomial(dist.probs, 1, generator=gen).squeeze(1)
        ro.actions[t], ro.logprobs[t], ro.values[t] = action, dist.log_prob(action), value
        # One-hot p_i: the engine executes exactly the action sampled here.
        env.probs_t.copy_(eye[action])
        env.intend(sample=False)
        env.negotiate("max-id")
        _, _, rew, dones, info = env.step(compute_rewards=True)
        ro.rewards[t] = torch.from_numpy(rew)
        next_start = torch.from_numpy(dones.astype(np.float32))[env_of_agent]
        episodes.extend(info["episodes"])
    return state, next_start, episodes


class Unroll(nn.Module):
    """`replay` as one module call, so that DDP sees one forward per backward."""

    def __init__(self, net: IntentionNet):
        super().__init__()
        self.net = net

    def forward(self, obs, vec, starts, state, layout):
        return replay(self.net, obs, vec, starts, state, layout)


def train(args: PPOArgs, progress=None) -> dict:
    check_args(args)
    ranks, device = distributed.setup(torch_device(args.device))
    seed_everything(args)
    # Sampling and minibatch order per rank; the iteration's kind the same on every rank.
    gen = torch.Generator().manual_seed(ranks.seed(args.seed))
    decide = torch.Generator().manual_seed(args.seed)
    out = run_dir(args) if ranks.main else None

    env = make_env(dataclasses.replace(args, seed=ranks.seed(args.seed)))
    set_teacher(env, args)
    A, E, S = env.num_agents, env.num_envs, args.rollout_steps
    net = IntentionNet(dataclasses.replace(SIZES[args.size], fov=env.fov, guidance=env.guidance))
    net.to(device)
    optimizer = torch.optim.Adam(net.parameters(), lr=args.learning_rate, eps=1e-5)
    iteration, agent_steps, episodes_done, elapsed_before = 0, 0, 0, 0.0
    if args.init:
        # weights only: a network trained on the paper's channels may start a guided one
        net.load_state_dict(load_checkpoint(args.init, fov=env.fov)[0].state_dict())
    if args.resume:
        loaded, ck = load_checkpoint(args.resume, fov=env.fov, guidance=env.guidance)
        net.load_state_dict(loaded.state_dict())
        if ck.get("optimizer"):
            optimizer.load_state_dict(ck["optimizer"])
            # Adam's moments carry over, the rate comes from the command line, so a run
            # can continue at a lower rate (load_state_dict would restore the old one).
            for group in optimizer.param_groups:
                group["lr"] = args.learning_rate
        iteration = ck["extra"].get("iteration", 0)
        agent_steps = ck["step"]
        episodes_done = ck["extra"].get("episodes", 0)
        elapsed_before = elapsed_of(ck)
        gen.manual_seed(ranks.seed(args.seed) + iteration)
        decide.manual_seed(args.seed + iteration)
    layout = AgentLayout.from_offsets(env.agent_offsets).to(device)
    mb_envs = E // args.minibatches

    ro = Rollout.allocate(S, env, net)
    student = make_student(args.collect_engine, net, env)

    unroll = distributed.wrap(Unroll(net), ranks, device)
    env.reset(ranks.seed(args.seed) + iteration)
    state = net.initial_state(A)
    next_start = torch.ones(A)
    recent: list[dict] = []
    if ranks.main:
        metrics = MetricsLog(out / "metrics.csv", resume_at=iteration if args.resume else None)
    clock = Clock(args.time_limit_min, elapsed_before)
    history = []

    while agent_steps < args.total_agent_steps:
        if distributed.agree(clock.out_of_time() or stop_requested(), ranks):
            break
        t_iter = time.time()
        imitate = torch.rand(1, generator=decide).item() < args.imitation_share
        teacher_drives = args.imitation_drive == "expert" or (
            args.imitation_drive == "mixed"
            and torch.rand(1, generator=decide).item() >= args.dagger_share
        )
        labelled = imitate or args.il_coef > 0

        # ---- ALGO LOGIC: roll out S steps -------------------------------------------
        state, next_start, episodes = collect(
            env,
            student,
            ro,
            state,
            next_start,
            imitate=imitate,
            teacher_drives=teacher_drives,
            labelled=labelled,
            teacher=args.teacher,
            gen=gen,
        )
        recent.extend(episodes)
        episodes_done += len(episodes)
        agent_steps += S * A * ranks.world
        t_update = time.time()
        recent = recent[-200:]

        # ---- ALGO LOGIC: the update ----------------------------------------------------
        # Minibatches are (a window of `bptt` timesteps) x (a subset of whole envs, so
        # message attention stays inside each env), replayed from the stored state.
        # The experience was collected on the CPU; the update runs on --device.
        pg_l = v_l = ent_l = il_l = kl = float("nan")
        up = ro.to(device)
        if not imitate:
            with torch.no_grad():
                keep = (1 - next_start)[:, None]
                next_value = net(
                    env.obs_t.to(device),
                    env.vec_t.to(device),
                    tuple((s * keep).to(device) for s in state),
                    layout,
                )[1]
            advantages = gae(
                up.rewards,
                up.values,
                up.starts,
                next_value,
                next_start.to(device),
                args.gamma,
                args.gae_lambda,
            )
            returns = advantages + up.values
        net.train()
        windows = [(w, min(w + args.bptt, S)) for w in range(0, S, args.bptt)]
        for _epoch in range(args.update_epochs):
            perm = torch.randperm(E, generator=gen)
            for w in torch.randperm(len(windows), generator=gen).tolist():
                t0, t1 = windows[w]
                for m in range(args.minibatches):
                    mb = perm[m * mb_envs : (m + 1) * mb_envs]
                    idx = agents_of(env, mb).to(device)
                    # envs may hold different team sizes (--agent-ladder): lay out this
                    # minibatch's envs as they are
                    counts = np.diff(env.agent_offsets)[mb.numpy()]
                    mb_layout = AgentLayout.from_offsets(np.concatenate([[0], np.cumsum(counts)]))
                    st0 = tuple(buf[t0, idx] for buf in up.stored)
                    logits_seq, value_seq = unroll(
                        up.obs[t0:t1, idx],
                        up.vec[t0:t1, idx],
                        up.starts[t0:t1, idx],
                        st0,
                        mb_layout.to(device),
                    )
                    if labelled:
                        il = nn.functional.cross_entropy(
                            logits_seq.reshape(-1, 5), up.expert[t0:t1, idx].reshape(-1)
                        )
                        il_l = il.item()
                    if imitate:
                        # 0 x value: every parameter takes part in the graph, as DDP expects
                        loss = il + 0.0 * value_seq.sum()
                    else:
                        d = torch.distributions.Categorical(logits=logits_seq)
                        logratio = d.log_prob(up.actions[t0:t1, idx]) - up.logprobs[t0:t1, idx]
                        ratio = logratio.exp()
                        with torch.no_grad():
                            kl = ((ratio - 1) - logratio).mean().item()
                        adv = advantages[t0:t1, idx]
                        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                        pg_loss = torch.max(
                            -adv * ratio, -adv * ratio.clamp(1 - args.clip_coef, 1 + args.clip_coef)
                        ).mean()
                        v_loss = 0.5 * ((value_seq - returns[t0:t1, idx]) ** 2).mean()
                        entropy = d.entropy().mean()
                        loss = pg_loss - args.ent_coef * entropy + args.vf_coef * v_loss
                        if args.il_coef > 0:
                            loss = loss + args.il_coef * il
                        pg_l, v_l, ent_l = pg_loss.item(), v_loss.item(), entropy.item()
                    optimizer.zero_grad()
                    loss.backward()
                    nn.utils.clip_grad_norm_(net.parameters(), args.max_grad_norm)
                    optimizer.step()
        net.eval()
        student.sync(net)
        iteration += 1

        # ---- TRY NOT TO MODIFY: logging and checkpoints ---------------------------------
        sr = float(np.mean([e["solved"] for e in recent])) if recent else float("nan")
        sps = S * A * ranks.world / (time.time() - t_iter)
        row = dict(
            iteration=iteration,
            agent_steps=agent_steps,
            episodes=episodes_done,
            kind="imitation" if imitate else "ppo",
            sr=sr,
            reward=float(ro.rewards.mean()),
            pg_loss=pg_l,
            v_loss=v_l,
            entropy=ent_l,
            il_loss=il_l,
            approx_kl=kl,
            agent_steps_per_s=sps,
            # where an iteration's time goes (the training profile): rollout vs update
            collect_s=t_update - t_iter,
            update_s=time.time() - t_update,
            seconds=clock.seconds(),
        )
        if args.lifelong:
            # lifelong episodes are never solved: their measure is goals per timestep
            row["throughput"] = (
                float(np.mean([e["goals_reached"] / max(e["steps"], 1) for e in recent]))
                if recent
                else float("nan")
            )
        if not ranks.main:
            continue
        metrics.write(row)
        history.append(row)
        if progress is not None:
            progress(row)
        if checkpoint_due(iteration, args.checkpoint_every):
            save(
                out / f"ckpt_{agent_steps}.pt",
                net,
                args,
                agent_steps,
                optimizer,
                iteration,
                episodes_done,
                clock.seconds(),
            )
    distributed.check_same_weights(net, ranks)
    distributed.teardown(ranks)
    if not ranks.main:
        return {
            "iterations": iteration,
            "agent_steps": agent_steps,
            "history": [],
            "checkpoint": None,
        }
    save(
        out / "final.pt",
        net,
        args,
        agent_steps,
        optimizer,
        iteration,
        episodes_done,
        clock.seconds(),
    )
    metrics.close()
    return {
        "iterations": iteration,
        "agent_steps": agent_steps,
        "history": history,
        "parameters": count_parameters(net),
        "checkpoint": str(out / "final.pt"),
        "interrupted": stop_requested(),
    }


def agents_of(env, envs) -> torch.Tensor:
    """Flat agent indices of the given envs, in env order (a minibatch of whole envs,
    so message attention stays within each env)."""
    off = env.agent_offsets
    return torch.cat([torch.arange(int(off[e]), int(off[e + 1])) for e in envs.tolist()])


def replay(net, obs, vec, starts, state, layout):
    """Run the network over a stored rollout in order, with gradients."""
    logits_seq, value_seq = [], []
    for t in range(obs.shape[0]):
        keep = (1 - starts[t])[:, None]
        state = tuple(s * keep for s in state)
        logits, value, _, state = net(obs[t], vec[t], state, layout)
        logits_seq.append(logits)
        value_seq.append(value)
    return torch.stack(logits_seq), torch.stack(value_seq)


def gae(rewards, values, starts, next_value, next_start, gamma, lam):
    """Generalized advantage estimation; an episode boundary sits before each start."""
    S = rewards.shape[0]
    adv = torch.zeros_like(rewards)
    last = torch.zeros_like(next_value)
    for t in reversed(range(S)):
        if t == S - 1:
            nonterminal, nv = 1 - next_start, next_value
        else:
            nonterminal, nv = 1 - starts[t + 1], values[t + 1]
        delta = rewards[t] + gamma * nv * nonterminal - values[t]
        last = delta + gamma * lam * nonterminal * last
        adv[t] = last
    return adv


def save(path, net, args, step, optimizer, iteration, episodes, elapsed_s):
    save_checkpoint(
        path,
        net,
        args=dataclasses.asdict(args),
        step=step,
        optimizer=optimizer,
        extra={"iteration": iteration, "episodes": episodes, "elapsed_s": elapsed_s},
    )
