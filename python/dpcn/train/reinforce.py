"""Stage 2: PNSE by REINFORCE with the shared return of eq. C6 (appendix C).

Read top to bottom: hyperparameters in ``ReinforceArgs`` (``train/config.py``), the
shared plumbing in ``train/common.py``; the
intention network is loaded and frozen; each update plays one training episode in every
env (training-mode negotiation: PNSE samples each decision set's winner, losers stay),
then weights each decision of timestep t by its env's team return from t, divided by the
number of super-agents K_t it had at t (eq. C6), and takes a gradient step on
-sum(log pi(v_k | s_k) * weight). ``baseline="mean"`` subtracts the batch mean of the
weights, an option to cut variance (measured against the plain form in docs/training.md).

``warm_start_updates`` > 0 first trains PNSE by supervision: the episode is
played the same way (PNSE samples the winners), but at every decision the teacher's next
move for each member is known, and the member whose proposal agrees with it is the
target winner of its conflict set (sets where no member, or more than one, agrees carry
no label); the loss is the cross-entropy of PNSE's pointer against that target.

Under ``torchrun --nproc_per_node N`` each rank plays its own envs (``train/distributed.py``)
and DDP averages the gradients of the update; rank 0 logs and checkpoints.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from dpcn.env import DPCNEnv, EnvConfig
from dpcn.nets.intention import IntentionPolicy, load_checkpoint
from dpcn.nets.pnse import PNSE, PNSEConfig, save_checkpoint, set_inputs
from dpcn.nets.pnse import load_checkpoint as load_pnse
from dpcn.train import distributed
from dpcn.train.common import (
    Clock,
    MetricsLog,
    checkpoint_due,
    elapsed_of,
    run_dir,
    seed_everything,
    stop_requested,
)
from dpcn.train.config import ReinforceArgs


def c6_weights(team_rewards: np.ndarray, supers: np.ndarray, gamma: float) -> np.ndarray:
    """Eq. C6's weight per (timestep, env): sum_{t'>=t} gamma^(t'-t) r_all^{t'} / K_t.

    team_rewards [T, E]: sum of all agents' rewards per timestep; supers [T, E]: K_t.
    Entries with K_t = 0 get weight 0 (no decision was taken there).
    """
    ret = np.zeros_like(team_rewards, dtype=np.float64)
    running = np.zeros(team_rewards.shape[1])
    for t in reversed(range(team_rewards.shape[0])):
        running = team_rewards[t] + gamma * running
        ret[t] = running
    return np.where(supers > 0, ret / np.maximum(supers, 1), 0.0)


def teacher_targets(members: np.ndarray, intentions: np.ndarray, teacher: np.ndarray):
    """Target winner of each conflict set: the one member whose current proposal is the
    teacher's next move (-1 when none or several agree).

    members [S, 5] (agent ids, -1 padding); intentions, teacher [A]: actions 0..4.
    """
    idx = np.maximum(members, 0)
    agree = (members >= 0) & (intentions[idx] == teacher[idx])
    one = agree.sum(1) == 1
    return np.where(one, agree.argmax(1), -1)


def reinforce_loss(logp_chosen: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """-mean over decisions of log pi(v_k | s_k) * weight (gradient ascent on eq. C6)."""
    return -(logp_chosen * weights).mean()


class GreedyIntentions:
    """The built-in greedy policy (eps 0) in IntentionPolicy's shape, for training PNSE
    without an intention network (tests, ablations): c_i is all zeros."""

    def __init__(self, env, hidden_dim: int = 64):
        self.hidden = torch.zeros(env.num_agents, hidden_dim)
        self.hidden_dim = hidden_dim

    def act(self, env):
        return env.greedy_probs(), self.hidden

    def reset_done(self, dones) -> None:
        pass


def train(args: ReinforceArgs, progress=None, sources=None) -> dict:
    """Run stage 2. ``sources``: instance sources per env instead of ``args.map``."""
    from dpcn.checkpoints import INTENTION

    ranks, device = distributed.setup()
    seed_everything(args)
    gen = torch.Generator().manual_seed(ranks.seed(args.seed))  # sampling, per rank
    out = run_dir(args) if ranks.main else None
    intention_path = args.intention or str(INTENTION)
    greedy = intention_path == "greedy"
    cfg = EnvConfig(
        map=args.map,
        agents=args.agents,
        envs=args.envs,
        max_steps=args.episode_steps,
        mode="train",
        blocking=args.blocking,
        threads=args.threads,
        seed=ranks.seed(args.seed),
        greedy_eps=0.0 if greedy else 0.05,
    )
    env = DPCNEnv(cfg, sources=sources)
    if greedy:
        net, hidden_dim = None, 64
    else:
        net, _ = load_checkpoint(intention_path, fov=env.fov)
        for p in net.parameters():
            p.requires_grad_(False)  # stage 2: the intention network is frozen
        hidden_dim = net.cfg.lstm
    pnse = PNSE(PNSEConfig(hidden_dim=hidden_dim, width=args.width))
    update, elapsed_before = 0, 0.0
    if args.resume:
        loaded, ck = load_pnse(args.resume, hidden_dim=hidden_dim)
        pnse.load_state_dict(loaded.state_dict())
        update = ck["step"]
        elapsed_before = elapsed_of(ck)
    optimizer = torch.optim.Adam(pnse.parameters(), lr=args.learning_rate)
    model = distributed.wrap(pnse, ranks, device)  # the update's forward; play uses pnse itself
    if args.warm_start_updates and args.teacher == "lacam":
        env._world.set_teacher_budget(args.teacher_nodes, 0.0)
    E, T = env.num_envs, env.max_steps
    env_of_agent = env.env_of_agent
    if ranks.main:
        metrics = MetricsLog(out / "metrics.csv", resume_at=update if args.resume else None)
    clock, history = Clock(args.time_limit_min, elapsed_before), []

    while update < args.total_updates:
        if distributed.agree(clock.out_of_time() or stop_requested(), ranks):
            break
        # ---- ALGO LOGIC: one episode per env -------------------------------------------
        supervised = update < args.warm_start_updates
        env.reset(ranks.seed(args.seed) * 100_003 + update)
        policy = GreedyIntentions(env, hidden_dim) if greedy else IntentionPolicy(net, env)
        team = np.zeros((T, E))
        supers = np.zeros((T, E))
        alive = np.ones(E, bool)  # env still in this update's episode
        dec_h, dec_f, dec_m, dec_w, dec_t, dec_e, dec_y = [], [], [], [], [], [], []
        solved = np.zeros(E, bool)
        for t in range(T):
            if supervised:  # before act(): teacher_probs writes into env.probs
                teacher = env.teacher_probs(args.teacher).argmax(1)
            probs, _ = policy.act(env)
            env.intend(probs, sample=True)
            while True:
                sets = env.conflict_sets()
                if sets.n == 0:
                    break
                h, f, m = set_inputs(sets, policy.hidden, env.intentions(), env.vec)
                if supervised:  # proposals as the sets were formed, before resolve()
                    y = teacher_targets(sets.members, env.intentions(), teacher)
                with torch.no_grad():
                    logp = pnse(h, f, m)
                w = torch.multinomial(logp.exp(), 1, generator=gen).squeeze(1)
                env.resolve(w.numpy().astype(np.int32))
                keep = alive[sets.env]
                if keep.any():
                    k = torch.from_numpy(keep)
                    dec_h.append(h[k])
                    dec_f.append(f[k])
                    dec_m.append(m[k])
                    dec_w.append(w[k])
                    dec_t.append(np.full(int(keep.sum()), t))
                    dec_e.append(sets.env[keep].copy())
                    if supervised:
                        dec_y.append(torch.from_numpy(y[keep]))
                    np.add.at(supers[t], sets.env[keep], 1)
            _, _, rew, dones, info = env.step(compute_rewards=True)
            team[t] = np.bincount(env_of_agent, weights=rew, minlength=E) * alive
            for ep in info["episodes"]:
                if alive[ep["env"]]:
                    solved[ep["env"]] = ep["solved"]
            alive &= dones == 0
            policy.reset_done(dones)
            if not alive.any():
                break

        # ---- ALGO LOGIC: the REINFORCE update ------------------------------------------
        loss_v, ent_v, agree_v, n_dec = float("nan"), float("nan"), float("nan"), 0
        y = torch.cat(dec_y) if dec_y else torch.zeros(0, dtype=torch.long)
        has = y >= 0
        # every rank steps, or none: a lone rank would wait in the all-reduce
        if distributed.all_true(bool(dec_h) and (not supervised or bool(has.any())), ranks):
            logp = model(torch.cat(dec_h), torch.cat(dec_f), torch.cat(dec_m))
            t_idx = np.concatenate(dec_t)
            if supervised:
                loss = torch.nn.functional.nll_loss(logp[has], y[has])
                agree_v = float((logp[has].argmax(1) == y[has]).float().mean())
            else:
                weights = c6_weights(team, supers, args.gamma)
                wts = torch.from_numpy(weights[t_idx, np.concatenate(dec_e)]).float()
                if args.baseline == "mean":
                    wts = wts - wts.mean()
                chosen = logp.gather(1, torch.cat(dec_w)[:, None]).squeeze(1)
                loss = reinforce_loss(chosen, wts)
            optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(pnse.parameters(), 1.0)
            optimizer.step()
            lp = logp.detach().masked_fill(~torch.isfinite(logp), 0)
            ent_v = float(-(lp.exp() * lp).sum(1).mean())
            loss_v, n_dec = loss.item(), len(t_idx)
        update += 1

        # ---- TRY NOT TO MODIFY: logging and checkpoints ----------------------------------
        row = dict(
            update=update,
            episodes=update * E,
            kind="supervised" if supervised else "reinforce",
            sr=float(solved.mean()),
            team_return=float(team.sum(0).mean()),
            decisions=n_dec,
            loss=loss_v,
            entropy=ent_v,
            agreement=agree_v,
            seconds=clock.seconds(),
        )
        if not ranks.main:
            continue
        metrics.write(row)
        history.append(row)
        if progress is not None:
            progress(row)
        if checkpoint_due(update, args.checkpoint_every):
            save_checkpoint(
                out / f"pnse_{update}.pt",
                pnse,
                args=dataclasses.asdict(args),
                step=update,
                intention=intention_path,
                extra={"elapsed_s": clock.seconds()},
            )
    distributed.check_same_weights(pnse, ranks)
    distributed.teardown(ranks)
    if not ranks.main:
        return {"updates": update, "history": [], "checkpoint": None}
    save_checkpoint(
        out / "final.pt",
        pnse,
        args=dataclasses.asdict(args),
        step=update,
        intention=intention_path,
        extra={"elapsed_s": clock.seconds()},
    )
    metrics.close()
    return {
        "updates": update,
        "history": history,
        "checkpoint": str(out / "final.pt"),
        "interrupted": stop_requested(),
    }
