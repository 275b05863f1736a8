//! One env's episode: its instance source, its `State`, its seeded streams, the
//! negotiation in progress and the running episode record. Every call of the batch API
//! runs one of these methods on each env; the rules (`obs`, `reward`, `negotiate`,
//! `expert`) read the state through `State::view`.

use std::time::Instant;

use crate::error::{Error, Result};
use crate::grid::{NONE, NUM_ACTIONS};
use crate::guide::{GuideOrder, Guides};
use crate::instance::{Instance, InstanceSource};
use crate::lifelong::Tasks;
use crate::metrics::EpisodeRecord;
use crate::negotiate::{Negotiation, Phase, WinnerRule};
use crate::obs::{obs_len, write_observations, Guidance, VEC_LEN};
use crate::pibt::{one_hot, Pibt};
use crate::policy::{choose_intentions, greedy_probs};
use crate::reward::{compute_rewards, BlockScratch};
use crate::rng::{Rng, Stream};
use crate::shield::{ProbOrder, Progress, Sampling};
use crate::state::State;
use crate::teacher::LacamTeacher;

use super::{BuiltinPolicy, WorldConfig};

/// One environment: an instance being solved and the state of its current episode.
#[derive(Debug, Clone)]
pub struct Env {
    pub index: usize,
    pub source: InstanceSource,
    pub agents: usize,
    /// The current episode's instance, positions and last step.
    pub state: State,
    /// Global episode index of the current episode.
    pub episode: u64,
    /// Timestep within the episode.
    pub t: u32,
    /// False once this env has run its share of a fixed episode budget.
    pub active: bool,
    pub policy_rng: Rng,
    pub nego_rng: Rng,
    pub expert_rng: Rng,
    pub expert: Pibt,
    /// The expert's guide paths in lifelong MAPF (`guide.rs`).
    pub guides: Guides,
    /// The LaCAM teacher with its plan cache (`teacher.rs`).
    pub teacher: LacamTeacher,
    /// The planner found no solution within its budget per episode (the LaCAM policy
    /// or the LaCAM shield): the episode ends unsolved after this timestep.
    pub gave_up: bool,
    /// Per-agent progress for the sorted PIBT shield's stall rule (`shield.rs`).
    pub progress: Progress,
    /// Lifelong MAPF: where the next goals come from, and the goals reached.
    pub tasks: Tasks,
    /// Lifelong MAPF: goals reached at the last executed timestep (0 in one-shot).
    pub goals_last_step: u32,
    pub neg: Negotiation,
    /// Running record of the current episode.
    pub record: EpisodeRecord,
    /// Episodes finished since the last `take_episodes`.
    pub finished: Vec<EpisodeRecord>,
    /// Every agent's distance from its start to its first goal, read from the distance
    /// fields when the episode starts (the terms of the makespan and sum-of-costs lower
    /// bounds, without a second search per agent on a large map); `NONE`: unreachable.
    pub start_dist: Vec<u32>,
    /// Seconds the last reset took.
    pub reset_seconds: f64,
    /// Seconds spent in resets (`load`) since `World::reset`, auto-resets included.
    pub reset_seconds_total: f64,
    /// Seconds this env spent stepping and resetting in a headless rollout, and its resets.
    pub rollout_seconds: (f64, f64, u64),
    intentions: Vec<u8>,
    block: BlockScratch,
    // Env-owned buffers for the headless rollout (the Python path brings its own).
    pub(super) own_obs: Vec<f32>,
    pub(super) own_vec: Vec<f32>,
    own_probs: Vec<f32>,
}

impl Env {
    pub(super) fn new(index: usize, source: InstanceSource) -> Env {
        let agents = source.agents();
        Env {
            index,
            source,
            agents,
            state: State::default(),
            episode: 0,
            t: 0,
            active: false,
            policy_rng: Rng::from_keys(&[0]),
            nego_rng: Rng::from_keys(&[0]),
            expert_rng: Rng::from_keys(&[0]),
            expert: Pibt::default(),
            guides: Guides::default(),
            teacher: LacamTeacher::default(),
            gave_up: false,
            progress: Progress::default(),
            tasks: Tasks::default(),
            goals_last_step: 0,
            neg: Negotiation::default(),
            record: EpisodeRecord::default(),
            finished: vec![],
            start_dist: vec![],
            reset_seconds: 0.0,
            reset_seconds_total: 0.0,
            rollout_seconds: (0.0, 0.0, 0),
            intentions: vec![0; agents],
            block: BlockScratch::default(),
            own_obs: vec![],
            own_vec: vec![],
            own_probs: vec![0.0; agents * NUM_ACTIONS],
        }
    }

    /// Start global episode `episode`: build its instance, distance fields, streams.
    pub fn load(&mut self, cfg: &WorldConfig, seed: u64, episode: u64) -> Result<()> {
        let t0 = Instant::now();
        let inst = self.source.instance(seed, episode)?;
        if inst.agents() != self.agents {
            return Err(Error::config(
                "agents",
                inst.agents(),
                format!(
                    "env {} was built for {} agents; every instance of one env must have the same agent count",
                    self.index, self.agents
                ),
            ));
        }
        crate::limits::check_dist_memory(inst.agents(), inst.grid.cells(), cfg.dist_memory)?;
        self.state.dist.budget = cfg.dist_memory;
        if cfg.lifelong {
            let sequences = self.source.sequences(episode);
            let same_map = self
                .tasks
                .reset(&inst.grid, inst.agents(), sequences, seed, episode);
            self.state.load_lifelong(inst, same_map);
        } else {
            self.state.load(inst);
        }
        self.start_episode(cfg, seed, episode);
        self.reset_seconds = t0.elapsed().as_secs_f64();
        self.reset_seconds_total += self.reset_seconds;
        Ok(())
    }

    /// The streams, the expert and the record of an episode whose state is loaded.
    fn start_episode(&mut self, cfg: &WorldConfig, seed: u64, episode: u64) {
        self.episode = episode;
        self.t = 0;
        self.active = true;
        self.policy_rng = Rng::stream(seed, episode, Stream::Policy);
        self.nego_rng = Rng::stream(seed, episode, Stream::Negotiation);
        self.expert_rng = Rng::stream(seed, episode, Stream::Expert);
        let s = &self.state;
        self.start_dist.clear();
        self.start_dist
            .extend((0..s.pos.len()).map(|i| s.dist.dist(i, s.pos[i])));
        self.expert.reset(&self.state.dist, &self.state.pos);
        self.guides.clear();
        self.teacher
            .reset(Rng::stream(seed, episode, Stream::Teacher).next_u64());
        self.gave_up = false;
        self.neg.mode = cfg.mode;
        self.neg.max_rounds = cfg.max_rounds;
        self.neg.phase = Phase::NoIntentions;
        self.record = EpisodeRecord {
            env: self.index as u32,
            episode,
            agents: self.agents as u32,
            lifelong: cfg.lifelong,
            ..Default::default()
        };
    }

    /// Every agent's observation; with guided heuristic channels the guides are first
    /// brought up to this timestep (the same update the lifelong expert makes, so the
    /// network sees the guides its teacher follows).
    pub fn observe(&mut self, cfg: &WorldConfig, obs: &mut [f32], vec: &mut [f32]) {
        let guided = cfg.guidance == Guidance::Guide;
        if guided {
            let s = &self.state;
            self.guides.update(&s.grid, &s.dist, &s.pos, &s.goals);
        }
        let guides = guided.then_some(&self.guides);
        write_observations(&self.state.view(cfg.fov), guides, obs, vec);
    }

    pub fn greedy_probs(&self, eps: f32, out: &mut [f32]) {
        let s = &self.state;
        greedy_probs(&s.pos, &s.goals, &s.dist, eps, out);
    }

    /// The PIBT expert's joint move as one-hot p_i (5 floats per agent). Call once per
    /// timestep: it advances the expert's priorities (and in lifelong MAPF its guides).
    pub fn expert_probs(&mut self, cfg: &WorldConfig, out: &mut [f32]) {
        if cfg.lifelong {
            // Lifelong MAPF: PIBT follows congestion-aware guide paths (`guide.rs`).
            let s = &self.state;
            self.guides.update(&s.grid, &s.dist, &s.pos, &s.goals);
            let mut order = GuideOrder {
                grid: &s.grid,
                dist: &s.dist,
                rng: &mut self.expert_rng,
                guides: &self.guides,
            };
            self.expert.plan_with(
                &s.grid,
                &s.pos,
                &s.goals,
                &s.occ,
                &s.dist,
                &mut order,
                &mut self.intentions,
            );
            one_hot(&self.intentions, out);
            return;
        }
        let view = self.state.view(cfg.fov);
        self.expert.plan(
            view.grid,
            view.pos,
            view.goals,
            view.occ,
            view.dist,
            &mut self.expert_rng,
            &mut self.intentions,
        );
        one_hot(&self.intentions, out);
    }

    /// The LaCAM teacher's next joint move as one-hot p_i (`teacher.rs`); `max_steps`
    /// is the episode's step limit. One-shot only: the world's batch calls refuse it in
    /// lifelong mode.
    pub fn lacam_probs(&mut self, max_steps: u32, out: &mut [f32]) {
        self.teacher.step_limit = max_steps;
        let s = &self.state;
        let ids = (self.index as u32, self.episode, self.t);
        self.teacher.actions(
            &s.grid,
            &s.dist,
            &s.pos,
            &s.goals,
            &s.occ,
            ids,
            &mut self.intentions,
        );
        self.gave_up |= self.teacher.gave_up();
        one_hot(&self.intentions, out);
    }

    /// The PIBT shield: `probs` holds the policy's p_i on entry and the
    /// shield's collision-free joint move as one-hot p_i on return (`shield.rs`).
    /// `ties`: this timestep's tie-break fractions of the priorities (PNSE's,
    /// `shield::PnseTies`; None: the distance fractions).
    ///
    /// In lifelong MAPF a network that reads guided channels imitated guided PIBT, and
    /// the shield is that teacher's PIBT in all but the order after its first choice:
    /// the guide's next cell first (this timestep's guides: `observe` updated them),
    /// then p_i; classic PIBT; no stalled agent sampling. Picked on held-out generated
    /// maps against the one-shot shield's rules (lacam3's swap, sampling after
    /// `STALL_STEPS`): docs/results.md. One-shot networks imitated LaCAM, and there the
    /// guide's cell first lost solved instances (mazes 48 agents: 0.70 to 0.54).
    pub fn shield_pibt_probs(
        &mut self,
        cfg: &WorldConfig,
        probs: &mut [f32],
        sample: bool,
        ties: Option<&[f32]>,
    ) {
        let s = &self.state;
        self.progress.update(&s.dist, &s.pos, &s.goals, self.t == 0);
        let as_teacher = cfg.guidance == Guidance::Guide && cfg.lifelong;
        let mut order = ProbOrder {
            grid: &s.grid,
            dist: &s.dist,
            probs,
            sampling: match (sample, as_teacher) {
                (true, _) => Sampling::Always,
                (false, true) => Sampling::Never,
                (false, false) => Sampling::Stalled(&self.progress.stall),
            },
            rng: &mut self.expert_rng,
            guides: as_teacher.then_some(&self.guides),
        };
        // The other shields use lacam3's swap operation (it unties the corridor swaps
        // where PIBT's pushes livelock; docs/results.md); the expert's own steps keep
        // classic PIBT, whose labels the golden digests pin.
        let swap = std::mem::replace(&mut self.expert.swap, !as_teacher);
        self.expert.plan_with_ties(
            &s.grid,
            &s.pos,
            &s.goals,
            &s.occ,
            &s.dist,
            &mut order,
            ties,
            &mut self.intentions,
        );
        self.expert.swap = swap;
        one_hot(&self.intentions, probs);
    }

    /// Choose intentions from p_i and start negotiation. `first_agent` is this env's
    /// offset on the global agent axis (for error messages).
    pub fn intend(
        &mut self,
        cfg: &WorldConfig,
        probs: &[f32],
        sample: bool,
        first_agent: usize,
    ) -> Result<()> {
        choose_intentions(
            probs,
            sample,
            &mut self.policy_rng,
            first_agent,
            &mut self.intentions,
        )?;
        let view = self.state.view(cfg.fov);
        self.neg
            .begin(&view, &self.intentions, probs, &mut self.nego_rng);
        Ok(())
    }

    pub fn next_decisions(&mut self, cfg: &WorldConfig) -> usize {
        let view = self.state.view(cfg.fov);
        self.neg.next_decisions(&view, &mut self.nego_rng)
    }

    pub fn apply_winners(&mut self, cfg: &WorldConfig, winners: &[u8]) -> Result<()> {
        let view = self.state.view(cfg.fov);
        self.neg.apply_winners(winners, &view, &mut self.nego_rng)
    }

    pub fn builtin_winners(&mut self, cfg: &WorldConfig, rule: WinnerRule, out: &mut [u8]) {
        let view = self.state.view(cfg.fov);
        self.neg
            .builtin_winners(rule, &view, &mut self.nego_rng, out);
    }

    /// The whole negotiation with a fixed rule; returns its decision rounds.
    pub fn negotiate(&mut self, cfg: &WorldConfig, rule: WinnerRule) -> usize {
        let view = self.state.view(cfg.fov);
        self.neg.run(rule, &view, &mut self.nego_rng)
    }

    /// Execute the negotiated joint move; write rewards when asked. Returns true when
    /// the episode ended (solved, or the step limit reached).
    pub fn execute(&mut self, cfg: &WorldConfig, rewards: Option<&mut [f32]>) -> Result<bool> {
        self.check_intended("step")?;
        if self.neg.phase != Phase::Done && self.next_decisions(cfg) > 0 {
            return Err(Error::value(
                "env",
                self.index,
                "negotiation is unfinished: conflict sets still wait for winners",
            ));
        }
        let target = &self.neg.target;
        let executed = &self.neg.intention;
        let st = &mut self.state;
        // Count executed collisions rather than assume none: this is the invariant check.
        let mut collisions = 0u64;
        let mut moves = 0u64;
        for i in 0..self.agents {
            let c = target[i];
            if c == st.pos[i] {
                continue;
            }
            moves += 1;
            if !st.grid.is_free(c) {
                collisions += 1;
            }
            let j = st.occ[c as usize];
            if j != NONE && j as usize > i && target[j as usize] == st.pos[i] {
                collisions += 1;
            }
        }
        for i in 0..self.agents {
            if target[i] != st.pos[i] && st.occ[st.pos[i] as usize] == i as u32 {
                st.occ[st.pos[i] as usize] = NONE;
            }
        }
        for i in 0..self.agents {
            let c = target[i];
            if c != st.pos[i] {
                if st.occ[c as usize] != NONE {
                    collisions += 1;
                }
                st.occ[c as usize] = i as u32;
            }
        }
        debug_assert_eq!(collisions, 0, "executed collision in env {}", self.index);
        st.pos.copy_from_slice(target);
        st.last_action.copy_from_slice(executed);
        self.t += 1;
        // v_i carries the Table A1 reward without the block term, so observations are
        // the same whether or not a trainer asked for (blocking) rewards.
        let mut last_reward = std::mem::take(&mut st.last_reward);
        let (view, original) = (st.view(cfg.fov), &self.neg.original);
        compute_rewards(
            &view,
            original,
            executed,
            false,
            &mut self.block,
            &mut last_reward,
        );
        if let Some(out) = rewards {
            if cfg.blocking {
                compute_rewards(&view, original, executed, true, &mut self.block, out);
            } else {
                out.copy_from_slice(&last_reward);
            }
            self.record.reward += out.iter().map(|&r| r as f64).sum::<f64>();
        }
        st.last_reward = last_reward;
        self.record.moves += moves;
        self.record.collisions += collisions;
        self.record.add_report(&self.neg.report);
        self.neg.phase = Phase::NoIntentions;
        if cfg.lifelong {
            // Rewards above saw the goals just reached; the next observation, the
            // policies and the shields see the goals handed out here.
            self.goals_last_step = 0;
            for i in 0..self.agents {
                if st.pos[i] == st.goals[i] {
                    let next = self.tasks.next_goal(i, st.goals[i]);
                    st.set_goal(i, next);
                    self.goals_last_step += 1;
                }
            }
            self.record.goals_reached = self.tasks.total();
        }
        let solved = !cfg.lifelong && st.pos == st.goals;
        // A LaCAM run whose budget per episode is spent (or that proved the instance
        // unsolvable) ends here: "no solution within the budget".
        let done = solved || self.t >= cfg.max_steps || self.gave_up;
        if done {
            self.record.solved = solved;
            self.record.on_goal =
                st.pos.iter().zip(&st.goals).filter(|(p, g)| p == g).count() as u32;
            self.record.steps = self.t;
            self.finished.push(self.record);
        }
        Ok(done)
    }

    /// One whole timestep inside Rust: observe (optionally), greedy policy, fixed-rule
    /// negotiation, execution.
    pub fn step_builtin(
        &mut self,
        cfg: &WorldConfig,
        policy: BuiltinPolicy,
        rule: WinnerRule,
        sample: bool,
        observe: bool,
    ) -> Result<bool> {
        if observe {
            let per = obs_len(cfg.fov);
            let mut o = std::mem::take(&mut self.own_obs);
            let mut v = std::mem::take(&mut self.own_vec);
            o.resize(self.agents * per, 0.0);
            v.resize(self.agents * VEC_LEN, 0.0);
            self.observe(cfg, &mut o, &mut v);
            self.own_obs = o;
            self.own_vec = v;
        }
        let mut p = std::mem::take(&mut self.own_probs);
        match policy {
            BuiltinPolicy::Greedy => self.greedy_probs(cfg.greedy_eps, &mut p),
            BuiltinPolicy::Expert => self.expert_probs(cfg, &mut p),
            BuiltinPolicy::Random => p.fill(1.0 / NUM_ACTIONS as f32),
            BuiltinPolicy::Lacam => self.lacam_probs(cfg.max_steps, &mut p),
        }
        let r = self.intend(cfg, &p, sample, 0);
        self.own_probs = p;
        r?;
        self.negotiate(cfg, rule);
        self.execute(cfg, None)
    }

    /// Negotiation and execution need this timestep's intentions: without them the
    /// negotiation buffers are stale or empty.
    pub(crate) fn check_intended(&self, call: &str) -> Result<()> {
        if self.active && self.neg.phase == Phase::NoIntentions {
            return Err(Error::CallOrder(format!(
                "{call}() needs this timestep's intentions: call intend(probs) first (env {}, timestep {})",
                self.index, self.t
            )));
        }
        Ok(())
    }

    /// The current instance (for export to .map/.scen).
    pub fn instance(&self) -> Instance {
        self.state.instance()
    }

    /// The observation built last by `step_builtin` (headless rollouts and tests).
    pub fn own_observation(&self) -> (&[f32], &[f32]) {
        (&self.own_obs, &self.own_vec)
    }

    /// Move on to the next global episode of this env (`stride` = number of envs), or
    /// go inactive once it would be past the budget `total`.
    pub fn advance(
        &mut self,
        cfg: &WorldConfig,
        seed: u64,
        stride: u64,
        total: Option<u64>,
    ) -> Result<()> {
        let next = self.episode + stride;
        if total.is_some_and(|t| next >= t) {
            self.active = false;
            Ok(())
        } else {
            self.load(cfg, seed, next)
        }
    }
}
