//! The whole DPCN planner in Rust: per timestep and per env, observations, the intention
//! network's forward pass, intentions, negotiation rounds with PNSE (or a fixed rule)
//! picking each conflict set's winner, execution and auto-reset. One parallel pass over
//! envs per timestep, no Python round trip per negotiation round.
//!
//! Each agent's recurrent state (h, c, m) lives here, per env, and is zeroed whenever
//! its env starts a new episode. Results are a function of (seed, episode) like every
//! other rollout: the forward pass of an env depends only on that env.
//!
//! A shield (`shield.rs`, `lacam_shield.rs`) may stand between p_i and the intentions: its
//! collision-free joint move becomes one-hot p_i, so the negotiation that follows finds
//! no conflict set and execution and metrics are the same code as for every planner.

use std::sync::Mutex;

use super::lacam_shield::{LacamShield, RootNet, ShieldSearch};
use super::pnse::{Member, PnseScratch};
use super::shield_ties::PnseTies;
use super::{softmax, IntentionNet, IntentionScratch, Pnse};
use crate::error::{Error, Result};
use crate::grid::NUM_ACTIONS;
use crate::negotiate::WinnerRule;
use crate::obs::{field, Guidance, VEC_LEN};
use crate::pibt::one_hot;
use crate::planner::PlannerSpec;
use crate::rng::{Rng, Stream};
use crate::shield::{Shield, ShieldTies};
use crate::world::World;

/// What one env's agents carry between timesteps, plus scratch buffers: all sized
/// once for the env's agents, so a timestep allocates nothing.
#[derive(Debug, Default)]
struct EnvNet {
    net: IntentionScratch,
    pnse: PnseScratch,
    episode: Option<u64>,
    h: Vec<f32>,
    c: Vec<f32>,
    msg: Vec<f32>,
    hidden: Vec<f32>,
    obs: Vec<f32>,
    vec: Vec<f32>,
    logits: Vec<f32>,
    probs: Vec<f32>,
    winners: Vec<u8>,
    done: bool,
    lacam: LacamShield,
    /// The PIBT shields' PNSE tie-break (`ShieldTies::Pnse`).
    ties: PnseTies,
    actions: Vec<u8>,
    /// The episode's key of the LaCAM shield's streams.
    key: u64,
}

pub struct NativePlanner {
    pub intention: IntentionNet,
    /// PNSE: picks the winners where the spec's winner is `Pnse`, and breaks the PIBT
    /// shields' priority ties where its `shield_ties` is `Pnse`.
    pub pnse: Option<Pnse>,
    /// What this planner runs (policy, winner, shield, ties, LaCAM budget, sampling);
    /// checked again by `step`, so a field changed after `new` cannot slip through.
    pub spec: PlannerSpec,
    envs: Vec<Mutex<EnvNet>>,
    /// The world's agent offsets (for error messages), copied when they change.
    offsets: Vec<usize>,
}

impl NativePlanner {
    pub fn new(
        intention: IntentionNet,
        pnse: Option<Pnse>,
        spec: PlannerSpec,
    ) -> Result<NativePlanner> {
        let planner = NativePlanner {
            intention,
            pnse,
            spec,
            envs: Vec::new(),
            offsets: Vec::new(),
        };
        planner.check()?;
        Ok(planner)
    }

    /// The spec's own check, and the weights it needs.
    pub fn check(&self) -> Result<()> {
        self.spec.check()?;
        match &self.pnse {
            Some(p) => p.check_hidden(self.intention.cfg.lstm, "the PNSE weights"),
            None if self.spec.needs_pnse() => {
                let flag = if self.spec.winner == WinnerRule::Pnse {
                    "--winner pnse"
                } else {
                    "--shield-ties pnse"
                };
                Err(Error::config(
                    "pnse",
                    "",
                    format!("{flag} needs PNSE weights (--pnse FILE)"),
                ))
            }
            None => Ok(()),
        }
    }

    /// Every search of the LaCAM shield since the last call, env by env.
    pub fn take_shield_log(&mut self) -> Vec<ShieldSearch> {
        let envs = self.envs.iter_mut();
        envs.flat_map(|s| std::mem::take(&mut s.get_mut().expect("no holder").lacam.log))
            .collect()
    }

    /// One timestep of every active env; `dones[e]` is 1 where env e's episode ended
    /// (it has then moved on to its next episode, or gone inactive).
    pub fn step(&mut self, world: &mut World, dones: &mut [u8]) -> Result<()> {
        if dones.len() != world.num_envs() {
            return Err(Error::Shape {
                name: "dones".into(),
                expected: world.num_envs(),
                actual: dones.len(),
            });
        }
        super::intention::check_world(&self.intention.cfg, &world.cfg)?;
        self.check()?;
        self.spec.check_episode(world.cfg.lifelong)?;
        if self.envs.len() != world.num_envs() {
            self.envs = (0..world.num_envs())
                .map(|_| Mutex::new(EnvNet::default()))
                .collect();
        }
        let (seed, total, stride) = (world.seed, world.total_episodes, world.num_envs() as u64);
        if self.offsets != world.offsets {
            self.offsets.clone_from(&world.offsets);
        }
        let offsets = &self.offsets;
        let spec = &self.spec;
        let (net, pnse, rule, sample) = (
            &self.intention,
            self.pnse.as_ref(),
            spec.winner,
            spec.sample,
        );
        let (shield, budget) = (spec.shield, spec.lacam);
        let tie_pnse = match spec.shield_ties {
            ShieldTies::Pnse => pnse,
            ShieldTies::Distance => None,
        };
        // PNSE picks winners only for --winner pnse: it may be loaded for the ties alone.
        let pnse = pnse.filter(|_| rule == WinnerRule::Pnse);
        let states = &self.envs;
        let per = net.obs_len();
        let l = net.cfg.lstm;
        world.par_envs(|env, cfg| {
            let mut guard = states[env.index].lock().expect("one env, one lock holder");
            let s = &mut *guard;
            s.done = false;
            if !env.active {
                return Ok(());
            }
            let n = env.agents;
            if s.h.len() != n * l {
                s.h = vec![0.0; n * l];
                s.c = vec![0.0; n * l];
                s.msg = vec![0.0; n * net.cfg.msg_dim];
                s.hidden = vec![0.0; n * l];
                s.obs = vec![0.0; n * per];
                s.vec = vec![0.0; n * VEC_LEN];
                s.logits = vec![0.0; n * NUM_ACTIONS];
                s.probs = vec![0.0; n * NUM_ACTIONS];
                s.actions = vec![0; n];
            } else if s.episode != Some(env.episode) {
                s.h.fill(0.0);
                s.c.fill(0.0);
                s.msg.fill(0.0);
            }
            if s.episode != Some(env.episode) {
                s.lacam.reset();
                s.lacam.budget = budget;
                s.lacam.refine =
                    spec.lacam_options.refine && spec.lacam_options.iterative_refinement;
                s.key = Rng::stream(seed, env.episode, Stream::Teacher).next_u64();
            }
            s.episode = Some(env.episode);
            env.observe(cfg, &mut s.obs, &mut s.vec);
            net.forward(
                &mut s.net,
                n,
                &s.obs,
                &s.vec,
                &mut s.h,
                &mut s.c,
                &mut s.msg,
                &mut s.logits,
                &mut s.hidden,
                None,
            );
            for (lg, p) in s
                .logits
                .chunks_exact(NUM_ACTIONS)
                .zip(s.probs.chunks_exact_mut(NUM_ACTIONS))
            {
                softmax(lg, p);
            }
            let planned = shield == Shield::Lacam && {
                let root = RootNet {
                    h: &s.h,
                    c: &s.c,
                    msg: &s.msg,
                    probs: &s.probs,
                };
                let ids = (env.index as u32, env.episode, env.t);
                s.lacam.actions(
                    net,
                    &env.state,
                    cfg.fov,
                    (cfg.guidance == Guidance::Guide).then_some(&env.guides),
                    root,
                    ids,
                    s.key,
                    cfg.max_steps,
                    &mut s.actions,
                )
            };
            if planned {
                one_hot(&s.actions, &mut s.probs);
            } else if shield == Shield::Lacam && s.lacam.gave_up() {
                // No solution within the budget: everybody stays, the episode ends.
                s.actions.fill(0);
                one_hot(&s.actions, &mut s.probs);
                env.gave_up = true;
            } else if shield != Shield::None {
                // pibt, pibt-sample, and the LaCAM shield's steps without a trajectory
                // (none before the step limit; sampled, the better PIBT shield). PNSE ties
                // only with pibt and pibt-sample (`PlannerSpec::check`), read from this
                // timestep's p_i, c_i and v_i before the shield overwrites p_i.
                let ties = tie_pnse.map(|p| {
                    let view = env.state.view(cfg.fov);
                    s.ties.compute(
                        p,
                        &view,
                        &s.probs,
                        &s.hidden,
                        l,
                        &s.vec,
                        &env.expert.priority,
                    )
                });
                env.shield_pibt_probs(cfg, &mut s.probs, shield != Shield::Pibt, ties);
            }
            env.intend(cfg, &s.probs, sample, offsets[env.index])?;
            match pnse {
                Some(p) => loop {
                    if env.next_decisions(cfg) == 0 {
                        break;
                    }
                    s.winners.clear();
                    for &d in &env.neg.decisions {
                        let set = &env.neg.sets[d as usize];
                        let mut members = [Member {
                            hidden: &[],
                            intention: 0,
                            dist: 0.0,
                        }; crate::negotiate::MAX_SET];
                        for (j, &m) in set.members().iter().enumerate() {
                            let m = m as usize;
                            members[j] = Member {
                                hidden: &s.hidden[m * l..(m + 1) * l],
                                intention: env.neg.intention[m],
                                dist: s.vec[m * VEC_LEN + field::GOAL_BFS],
                            };
                        }
                        let w = p.winner(&mut s.pnse, &members[..set.len as usize], set.kind);
                        s.winners.push(w as u8);
                    }
                    env.apply_winners(cfg, &s.winners)?;
                },
                None => {
                    env.negotiate(cfg, rule);
                }
            }
            if env.execute(cfg, None)? {
                s.done = true;
                env.advance(cfg, seed, stride, total)?;
            }
            Ok(())
        })?;
        for (d, s) in dones.iter_mut().zip(&self.envs) {
            *d = u8::from(s.lock().expect("no holder after the pass").done);
        }
        Ok(())
    }
}
