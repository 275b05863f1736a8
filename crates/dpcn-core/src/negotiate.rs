//! The negotiation phase (appendix B, docs/design.md, negotiation): intentions are simulated on the
//! image map, clashing agents form conflict sets (eq. B1), each set is a super-agent
//! that picks one winner, losers stay (training mode) or re-sample (test mode), and
//! rounds repeat until no conflict is left or the round bound triggers the fallback.
//!
//! Eq. B1 only forbids two agents on one cell and two agents swapping cells, so a
//! rotation of four agents around a 2x2 block and a train of agents each following
//! into the cell the one ahead vacates are both executed as they are.

use crate::error::{Error, Result};
use crate::grid::{Cell, NONE, NUM_ACTIONS};
use crate::rng::Rng;
use crate::state::View;

/// At most five agents can want one cell on a 4-connected grid (four neighbours and
/// the agent that stays there).
pub const MAX_SET: usize = 5;

/// A loser re-samples at most this many times per timestep (test mode).
pub const MAX_RESAMPLES: u8 = 5;

/// Default bound on negotiation rounds per timestep before the fallback.
pub const DEFAULT_MAX_ROUNDS: u32 = 16;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// Losers stay; a set holding an agent that stays has it as forced winner.
    #[default]
    Train,
    /// Losers re-sample from p_i over executable actions not yet tried this timestep.
    Test,
}

impl Mode {
    /// Every mode, in the order CLIs list them.
    pub const ALL: [Mode; 2] = [Mode::Train, Mode::Test];

    pub fn parse(s: &str) -> Result<Mode> {
        Mode::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| Error::config("mode", s, "expected train or test"))
    }

    /// One line for help texts.
    pub fn help(self) -> &'static str {
        match self {
            Mode::Train => "losers stay",
            Mode::Test => "losers re-sample",
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Mode::Train => "train",
            Mode::Test => "test",
        }
    }
}

/// How a super-agent picks its winner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WinnerRule {
    /// Learned pointer network: winners come from outside the core (Python).
    Pnse,
    /// Highest agent id wins (DPCN-without-PNSE).
    MaxId,
    /// Agents in view (itself included) / Euclidean distance to goal; on goal counts as
    /// infinite; ties go to the higher id (DPCN-with-HR).
    Hr,
    /// Uniform among members, from the env's negotiation stream.
    Random,
}

impl WinnerRule {
    /// Every rule, in the order CLIs list them: the one list the binding exports
    /// (`dpcn._core.WINNER_RULES`) and every CLI choice, schema enum and help text uses.
    pub const ALL: [WinnerRule; 4] = [
        WinnerRule::Pnse,
        WinnerRule::MaxId,
        WinnerRule::Hr,
        WinnerRule::Random,
    ];

    pub fn parse(s: &str) -> Result<WinnerRule> {
        WinnerRule::ALL
            .into_iter()
            .find(|r| r.name() == s)
            .ok_or_else(|| Error::config("winner", s, "expected pnse, max-id, hr or random"))
    }

    /// True for the rules the core decides alone (all but PNSE, whose winners come from
    /// the network in Python).
    pub fn is_fixed(self) -> bool {
        self != WinnerRule::Pnse
    }

    /// One line for help texts.
    pub fn help(self) -> &'static str {
        match self {
            WinnerRule::Pnse => "the learned pointer network (needs a learned policy)",
            WinnerRule::MaxId => "highest agent id (the paper's DPCN-without-PNSE)",
            WinnerRule::Hr => "agents in view / distance to goal (DPCN-with-HR)",
            WinnerRule::Random => "uniform among the members",
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            WinnerRule::Pnse => "pnse",
            WinnerRule::MaxId => "max-id",
            WinnerRule::Hr => "hr",
            WinnerRule::Random => "random",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum SetKind {
    /// 2..5 agents whose next cell is the same (an agent that stays counts).
    Vertex = 0,
    /// Two agents swapping cells.
    Edge = 1,
}

/// One conflict set (a super-agent). Members are local agent ids, ascending.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConflictSet {
    pub kind: SetKind,
    /// The contested cell (vertex) or the cell the lower-id member wants (edge).
    pub cell: Cell,
    pub len: u8,
    pub members: [u32; MAX_SET],
    /// Index into `members` of a winner fixed by the rules (no decision to make).
    pub forced: Option<u8>,
}

impl ConflictSet {
    pub fn members(&self) -> &[u32] {
        &self.members[..self.len as usize]
    }
}

/// What negotiation did in one timestep (docs/design.md, negotiation report).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StepReport {
    /// Conflict sets seen over all rounds.
    pub conflict_sets: u32,
    /// Sets that needed a winner decision (forced sets excluded).
    pub decisions: u32,
    /// Negotiation rounds that resolved at least one set.
    pub rounds: u32,
    /// Re-samples of losers and invalid intentions (test mode).
    pub resamples: u32,
    /// 1 when the round bound was hit and the fallback ran.
    pub fallbacks: u32,
}

/// Where the round machine stands within one timestep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Phase {
    /// No intentions given yet this timestep (after a reset or an executed step).
    #[default]
    NoIntentions,
    /// Intentions given; the next round's sets are not handed out yet.
    Idle,
    /// Decision sets were handed out; waiting for winners.
    Pending,
    /// No conflict left: the targets are the joint move.
    Done,
}

/// Index into `set.members` of the winner chosen by a fixed rule.
pub fn builtin_winner(rule: WinnerRule, set: &ConflictSet, view: &View, rng: &mut Rng) -> u8 {
    let members = set.members();
    match rule {
        WinnerRule::MaxId | WinnerRule::Pnse => (members.len() - 1) as u8,
        WinnerRule::Random => rng.below(members.len() as u64) as u8,
        WinnerRule::Hr => {
            let mut best = 0usize;
            let mut best_score = f64::NEG_INFINITY;
            // Members ascend by id, so `>=` hands ties to the higher id.
            for (k, &m) in members.iter().enumerate() {
                let s = view.hr_score(m as usize);
                if s >= best_score {
                    best_score = s;
                    best = k;
                }
            }
            best as u8
        }
    }
}

/// The per-env round state machine; all buffers are reused across timesteps.
#[derive(Debug, Clone, Default)]
pub struct Negotiation {
    pub mode: Mode,
    pub max_rounds: u32,
    /// The intention the policy chose (collision reward when it is not executed).
    pub original: Vec<u8>,
    /// The current proposal; the executed action once `phase == Done`.
    pub intention: Vec<u8>,
    /// Next cell under the current proposal.
    pub target: Vec<Cell>,
    /// Bit a set: action a was tried this timestep.
    pub tried: Vec<u8>,
    pub resamples: Vec<u8>,
    /// No executable untried action left: the agent stays and wins every set it is in.
    pub fixed: Vec<bool>,
    /// p_i of each agent (5 per agent), kept for test-mode re-sampling.
    pub probs: Vec<f32>,
    /// All sets of the current round and the indices of those that need a decision.
    pub sets: Vec<ConflictSet>,
    pub decisions: Vec<u32>,
    pub round: u32,
    pub phase: Phase,
    pub report: StepReport,
    loser: Vec<bool>,
    cell_stamp: Vec<u32>,
    cell_head: Vec<u32>,
    cell_count: Vec<u8>,
    next_in_cell: Vec<u32>,
    stamp: u32,
    scratch_winners: Vec<u8>,
}

impl Negotiation {
    pub fn new(mode: Mode, max_rounds: u32) -> Self {
        Negotiation {
            mode,
            max_rounds,
            ..Default::default()
        }
    }

    /// Start a timestep from the policy's intentions and p_i (5 floats per agent).
    /// Invalid intentions (into an obstacle or off the map) become stay (training mode)
    /// or are re-sampled like a loser's (test mode).
    pub fn begin(&mut self, view: &View, intentions: &[u8], probs: &[f32], rng: &mut Rng) {
        let n = view.pos.len();
        let cells = view.grid.cells();
        debug_assert_eq!(intentions.len(), n);
        debug_assert_eq!(probs.len(), n * NUM_ACTIONS);
        self.original.clear();
        self.original.extend_from_slice(intentions);
        self.intention.clear();
        self.intention.extend_from_slice(intentions);
        self.probs.clear();
        self.probs.extend_from_slice(probs);
        self.target.resize(n, 0);
        self.tried.clear();
        self.tried.resize(n, 0);
        self.resamples.clear();
        self.resamples.resize(n, 0);
        self.fixed.clear();
        self.fixed.resize(n, false);
        self.loser.clear();
        self.loser.resize(n, false);
        self.next_in_cell.resize(n, NONE);
        self.size_cells(cells);
        self.round = 0;
        self.report = StepReport::default();
        self.sets.clear();
        self.decisions.clear();
        for i in 0..n {
            match view.grid.step(view.pos[i], intentions[i] as usize) {
                Some(c) => self.target[i] = c,
                None => match self.mode {
                    Mode::Train => {
                        self.intention[i] = 0;
                        self.target[i] = view.pos[i];
                    }
                    Mode::Test => self.resample(i, view, rng),
                },
            }
        }
        self.phase = Phase::Idle;
    }

    /// Test mode: draw a new action for `agent` from p_i restricted to executable
    /// actions not yet tried; none left (or no mass on them): stay, fixed.
    fn resample(&mut self, agent: usize, view: &View, rng: &mut Rng) {
        let pos = view.pos[agent];
        self.tried[agent] |= 1 << self.intention[agent];
        let p = &self.probs[agent * NUM_ACTIONS..(agent + 1) * NUM_ACTIONS];
        let mut mass = 0.0f32;
        let mut options = [NONE; NUM_ACTIONS];
        if self.resamples[agent] < MAX_RESAMPLES {
            for a in 0..NUM_ACTIONS {
                if self.tried[agent] & (1 << a) == 0 {
                    if let Some(c) = view.grid.step(pos, a) {
                        options[a] = c;
                        mass += p[a];
                    }
                }
            }
        }
        self.resamples[agent] += 1;
        self.report.resamples += 1;
        if mass <= 0.0 {
            self.intention[agent] = 0;
            self.target[agent] = pos;
            self.fixed[agent] = true;
            return;
        }
        let u = rng.next_f32() * mass;
        let mut acc = 0.0f32;
        let mut chosen = NUM_ACTIONS;
        for a in 0..NUM_ACTIONS {
            if options[a] != NONE && p[a] > 0.0 {
                acc += p[a];
                chosen = a;
                if u < acc {
                    break;
                }
            }
        }
        self.intention[agent] = chosen as u8;
        self.target[agent] = options[chosen];
    }

    /// The per-cell buffers, sized for a map of `cells` (reallocated only when it changes).
    fn size_cells(&mut self, cells: usize) {
        if self.cell_stamp.len() != cells {
            self.cell_stamp = vec![0; cells];
            self.cell_head = vec![NONE; cells];
            self.cell_count = vec![0; cells];
            self.stamp = 0;
        }
    }

    /// The conflict sets (eq. B1) that `intentions` would form in a first negotiation
    /// round, without starting a negotiation: intentions into an obstacle or off the map
    /// count as stay (training mode's rule, so no stream is drawn), and `forced` follows
    /// training mode. A PIBT shield's PNSE tie-break reads them (`shield::PnseTies`);
    /// buffers are reused, so a call allocates nothing once sizes are reached.
    pub fn first_round_sets(&mut self, view: &View, intentions: &[u8]) -> &[ConflictSet] {
        let n = view.pos.len();
        let cells = view.grid.cells();
        debug_assert_eq!(intentions.len(), n);
        self.mode = Mode::Train;
        self.target.resize(n, 0);
        self.next_in_cell.resize(n, NONE);
        self.size_cells(cells);
        for i in 0..n {
            self.target[i] = view
                .grid
                .step(view.pos[i], intentions[i] as usize)
                .unwrap_or(view.pos[i]);
        }
        self.find_sets(view);
        &self.sets
    }

    /// Build the conflict sets of the current proposals (eq. B1).
    fn find_sets(&mut self, view: &View) {
        let n = view.pos.len();
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.cell_stamp.fill(0);
            self.stamp = 1;
        }
        for i in 0..n {
            let c = self.target[i] as usize;
            if self.cell_stamp[c] != self.stamp {
                self.cell_stamp[c] = self.stamp;
                self.cell_head[c] = i as u32;
                self.cell_count[c] = 1;
                self.next_in_cell[i] = NONE;
            } else {
                self.next_in_cell[i] = self.cell_head[c];
                self.cell_head[c] = i as u32;
                self.cell_count[c] += 1;
            }
        }
        self.sets.clear();
        self.decisions.clear();
        for i in 0..n {
            let c = self.target[i];
            // The head of a cell's list is its highest id: emit each set once.
            if self.cell_count[c as usize] > 1 && self.cell_head[c as usize] == i as u32 {
                let mut members = [NONE; MAX_SET];
                let mut len = 0usize;
                let mut a = i as u32;
                while a != NONE {
                    members[len] = a;
                    len += 1;
                    a = self.next_in_cell[a as usize];
                }
                members[..len].reverse();
                self.push_set(SetKind::Vertex, c, members, len, view);
            }
        }
        for i in 0..n {
            let c = self.target[i];
            if c == view.pos[i] {
                continue;
            }
            let j = view.occ[c as usize];
            if j != NONE && j as usize > i && self.target[j as usize] == view.pos[i] {
                let mut members = [NONE; MAX_SET];
                members[0] = i as u32;
                members[1] = j;
                self.push_set(SetKind::Edge, c, members, 2, view);
            }
        }
        self.report.conflict_sets += self.sets.len() as u32;
    }

    fn push_set(
        &mut self,
        kind: SetKind,
        cell: Cell,
        members: [u32; MAX_SET],
        len: usize,
        view: &View,
    ) {
        let forced = members[..len].iter().position(|&m| {
            let m = m as usize;
            match self.mode {
                Mode::Train => self.target[m] == view.pos[m],
                Mode::Test => self.fixed[m],
            }
        });
        if forced.is_none() {
            self.decisions.push(self.sets.len() as u32);
        }
        self.sets.push(ConflictSet {
            kind,
            cell,
            len: len as u8,
            members,
            forced: forced.map(|k| k as u8),
        });
    }

    /// Advance to the next round that needs winners. Returns the number of decision
    /// sets (0: negotiation is over and `target` is collision-free). Rounds whose sets
    /// are all forced are resolved here; at the round bound the fallback runs.
    pub fn next_decisions(&mut self, view: &View, rng: &mut Rng) -> usize {
        loop {
            self.find_sets(view);
            if self.sets.is_empty() {
                self.phase = Phase::Done;
                return 0;
            }
            if self.round >= self.max_rounds {
                self.fallback(view);
                self.phase = Phase::Done;
                return 0;
            }
            if self.decisions.is_empty() {
                self.resolve_round(&[], view, rng);
                continue;
            }
            self.phase = Phase::Pending;
            return self.decisions.len();
        }
    }

    /// Apply one winner per decision set (an index into its members) and treat the
    /// losers. `winners[k]` belongs to `sets[decisions[k]]`.
    pub fn apply_winners(&mut self, winners: &[u8], view: &View, rng: &mut Rng) -> Result<()> {
        if self.phase != Phase::Pending {
            return Err(Error::value(
                "winners",
                0,
                "no conflict sets are waiting for winners (call conflict_sets first)",
            ));
        }
        if winners.len() != self.decisions.len() {
            return Err(Error::Shape {
                name: "winners".into(),
                expected: self.decisions.len(),
                actual: winners.len(),
            });
        }
        for (k, &w) in winners.iter().enumerate() {
            let len = self.sets[self.decisions[k] as usize].len;
            if w >= len {
                return Err(Error::value(
                    "winners",
                    k,
                    format!("winner index {w} but conflict set {k} has {len} members"),
                ));
            }
        }
        self.resolve_round(winners, view, rng);
        self.phase = Phase::Idle;
        Ok(())
    }

    fn resolve_round(&mut self, winners: &[u8], view: &View, rng: &mut Rng) {
        let mut k = 0;
        for s in 0..self.sets.len() {
            let set = self.sets[s];
            let w = match set.forced {
                Some(f) => f,
                None => {
                    k += 1;
                    winners[k - 1]
                }
            };
            for (idx, &m) in set.members().iter().enumerate() {
                if idx != w as usize {
                    self.loser[m as usize] = true;
                }
            }
        }
        self.report.decisions += k as u32;
        self.round += 1;
        self.report.rounds = self.round;
        for i in 0..view.pos.len() {
            if !self.loser[i] {
                continue;
            }
            self.loser[i] = false;
            match self.mode {
                Mode::Train => {
                    self.intention[i] = 0;
                    self.target[i] = view.pos[i];
                }
                Mode::Test => self.resample(i, view, rng),
            }
        }
    }

    /// Past the round bound: everyone still in conflict stays, then every mover whose
    /// target holds a stayer stays too, until none is left (all-stay is collision-free,
    /// so this always ends in a valid joint move).
    fn fallback(&mut self, view: &View) {
        self.report.fallbacks += 1;
        for s in 0..self.sets.len() {
            let set = self.sets[s];
            for &m in set.members() {
                self.intention[m as usize] = 0;
                self.target[m as usize] = view.pos[m as usize];
            }
        }
        loop {
            let mut changed = false;
            for i in 0..view.pos.len() {
                if self.target[i] == view.pos[i] {
                    continue;
                }
                let j = view.occ[self.target[i] as usize];
                if j != NONE && self.target[j as usize] == view.pos[j as usize] {
                    self.intention[i] = 0;
                    self.target[i] = view.pos[i];
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
    }

    /// The whole negotiation with a fixed winner rule, inside Rust. Returns the number
    /// of decision rounds (rounds that needed a winner from the rule).
    pub fn run(&mut self, rule: WinnerRule, view: &View, rng: &mut Rng) -> usize {
        let mut winners = std::mem::take(&mut self.scratch_winners);
        let mut rounds = 0;
        while self.next_decisions(view, rng) > 0 {
            rounds += 1;
            winners.clear();
            for &d in &self.decisions {
                winners.push(builtin_winner(rule, &self.sets[d as usize], view, rng));
            }
            self.resolve_round(&winners, view, rng);
        }
        self.scratch_winners = winners;
        rounds
    }

    /// Fill `out` with the fixed rule's winners for the pending decision sets.
    pub fn builtin_winners(&self, rule: WinnerRule, view: &View, rng: &mut Rng, out: &mut [u8]) {
        for (k, &d) in self.decisions.iter().enumerate() {
            out[k] = builtin_winner(rule, &self.sets[d as usize], view, rng);
        }
    }
}
