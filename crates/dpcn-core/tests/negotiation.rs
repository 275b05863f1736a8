//! The negotiation state machine on hand-built scenes (appendix B, docs/design.md, negotiation), driven
//! through `Negotiation` directly with tiny ASCII maps and hand-set probabilities.
//!
//! Actions: 0 stay, 1 up, 2 down, 3 left, 4 right.

use std::sync::Arc;

use dpcn_core::grid::{Cell, Grid, NONE, NUM_ACTIONS};
use dpcn_core::instance::Instance;
use dpcn_core::negotiate::{
    builtin_winner, ConflictSet, Mode, Negotiation, Phase, SetKind, WinnerRule, DEFAULT_MAX_ROUNDS,
};
use dpcn_core::rng::Rng;
use dpcn_core::state::{State, View};
use dpcn_core::Error;

const S: u8 = 0;
const U: u8 = 1;
const D: u8 = 2;
const L: u8 = 3;
const R: u8 = 4;

/// A hand-built env: map, agent positions, goals, and the `State` built from them.
struct Fx {
    grid: Grid,
    pos: Vec<Cell>,
    goals: Vec<Cell>,
    fov: usize,
    state: State,
}

impl Fx {
    /// Agents at `agents` (row, col), in id order; goals default to the starts.
    fn new(map: &str, agents: &[(usize, usize)]) -> Fx {
        let grid = Grid::from_ascii(map).unwrap();
        let pos: Vec<Cell> = agents.iter().map(|&(r, c)| grid.cell(r, c)).collect();
        let mut occ = vec![NONE; grid.cells()];
        for (i, &p) in pos.iter().enumerate() {
            assert!(grid.is_free(p), "agent {i} on an obstacle");
            assert_eq!(occ[p as usize], NONE, "two agents on one cell");
            occ[p as usize] = i as u32;
        }
        let goals = pos.clone();
        Fx {
            grid,
            pos,
            goals,
            fov: 3,
            state: State::default(),
        }
        .built()
    }

    fn built(mut self) -> Fx {
        self.state = State::new(Instance {
            grid: Arc::new(self.grid.clone()),
            starts: self.pos.clone(),
            goals: self.goals.clone(),
        });
        self
    }

    fn with_goals(mut self, goals: &[(usize, usize)]) -> Fx {
        self.goals = goals.iter().map(|&(r, c)| self.grid.cell(r, c)).collect();
        self.built()
    }

    fn view(&self) -> View<'_> {
        self.state.view(self.fov)
    }

    fn c(&self, r: usize, c: usize) -> Cell {
        self.grid.cell(r, c)
    }

    fn cells(&self, rc: &[(usize, usize)]) -> Vec<Cell> {
        rc.iter().map(|&(r, c)| self.grid.cell(r, c)).collect()
    }
}

/// One-hot probabilities on each agent's intention (irrelevant in training mode).
fn onehot(intentions: &[u8]) -> Vec<f32> {
    let mut p = vec![0.0; intentions.len() * NUM_ACTIONS];
    for (i, &a) in intentions.iter().enumerate() {
        p[i * NUM_ACTIONS + a as usize] = 1.0;
    }
    p
}

/// One decision round as seen from outside: every set of the round (forced ones
/// included), the decision indices and the winners applied.
#[derive(Debug, Clone)]
struct Round {
    sets: Vec<ConflictSet>,
    decisions: Vec<u32>,
    winners: Vec<u8>,
}

/// Drive the round machine to the end with a fixed rule, recording each decision round.
fn drive(
    neg: &mut Negotiation,
    fx: &Fx,
    intentions: &[u8],
    probs: &[f32],
    rule: WinnerRule,
    rng: &mut Rng,
) -> Vec<Round> {
    let view = fx.view();
    neg.begin(&view, intentions, probs, rng);
    let mut rounds = vec![];
    loop {
        let k = neg.next_decisions(&view, rng);
        if k == 0 {
            assert_eq!(neg.phase, Phase::Done);
            break;
        }
        assert_eq!(neg.phase, Phase::Pending);
        assert_eq!(k, neg.decisions.len());
        let mut winners = vec![0u8; k];
        neg.builtin_winners(rule, &view, rng, &mut winners);
        rounds.push(Round {
            sets: neg.sets.clone(),
            decisions: neg.decisions.clone(),
            winners: winners.clone(),
        });
        neg.apply_winners(&winners, &view, rng).unwrap();
        assert!(rounds.len() < 100, "negotiation does not terminate");
    }
    assert_joint_ok(fx, &neg.target, &neg.intention);
    rounds
}

/// The joint move is executable: every target is the start or a free 4-neighbour, the
/// move matches the intention, no two targets are equal, no two agents swap.
fn assert_joint_ok(fx: &Fx, target: &[Cell], intention: &[u8]) {
    let n = fx.pos.len();
    assert_eq!(target.len(), n);
    for i in 0..n {
        assert_eq!(
            fx.grid.step(fx.pos[i], intention[i] as usize),
            Some(target[i]),
            "agent {i}: target does not match its executed intention"
        );
        for j in i + 1..n {
            assert_ne!(target[i], target[j], "agents {i} and {j} share a target");
            assert!(
                !(target[i] == fx.pos[j] && target[j] == fx.pos[i] && target[i] != fx.pos[i]),
                "agents {i} and {j} swap"
            );
        }
    }
}

fn members(s: &ConflictSet) -> Vec<u32> {
    s.members().to_vec()
}

fn report(neg: &Negotiation) -> [u32; 5] {
    let r = neg.report;
    [
        r.conflict_sets,
        r.decisions,
        r.rounds,
        r.resamples,
        r.fallbacks,
    ]
}

const OPEN5: &str = ".....\n.....\n.....\n.....\n.....\n";

// ---------------------------------------------------------------- vertex conflicts

/// 2, 3 and 4 movers converging on the centre: one vertex set of all of them, the
/// highest id wins (max-id), the others stay (training mode).
#[test]
fn vertex_conflicts_of_two_three_four_movers() {
    // movers toward (2,2): from the left (right), right (left), above (down), below (up)
    let all = [((2, 1), R), ((2, 3), L), ((1, 2), D), ((3, 2), U)];
    for n in 2..=4 {
        for mode in [Mode::Train, Mode::Test] {
            let agents: Vec<_> = all[..n].iter().map(|a| a.0).collect();
            let ints: Vec<u8> = all[..n].iter().map(|a| a.1).collect();
            let fx = Fx::new(OPEN5, &agents);
            // test mode: every loser's only other positive-mass option is stay
            let mut probs = onehot(&ints);
            for i in 0..n {
                probs[i * NUM_ACTIONS] = 0.5;
            }
            let mut neg = Negotiation::new(mode, DEFAULT_MAX_ROUNDS);
            let mut rng = Rng::from_keys(&[n as u64]);
            let rounds = drive(&mut neg, &fx, &ints, &probs, WinnerRule::MaxId, &mut rng);
            assert_eq!(rounds.len(), 1, "n={n} {mode:?}");
            let r = &rounds[0];
            assert_eq!(r.sets.len(), 1);
            let s = r.sets[0];
            assert_eq!(s.kind, SetKind::Vertex);
            assert_eq!(s.cell, fx.c(2, 2));
            assert_eq!(members(&s), (0..n as u32).collect::<Vec<_>>());
            assert_eq!(s.forced, None);
            assert_eq!(r.decisions, vec![0]);
            assert_eq!(r.winners, vec![(n - 1) as u8]);
            let mut want_t = fx.pos.clone();
            want_t[n - 1] = fx.c(2, 2);
            let mut want_i = vec![S; n];
            want_i[n - 1] = ints[n - 1];
            assert_eq!(neg.target, want_t, "n={n} {mode:?}");
            assert_eq!(neg.intention, want_i);
            assert_eq!(neg.original, ints);
            let resamples = if mode == Mode::Test { n as u32 - 1 } else { 0 };
            assert_eq!(report(&neg), [1, 1, 1, resamples, 0], "n={n} {mode:?}");
            assert!(neg.fixed.iter().all(|&f| !f));
        }
    }
}

/// Four movers plus the agent standing on the cell. Training mode: the stayer is the
/// forced winner, no decision. A second, independent pair in the same round makes the
/// forced set visible in `sets` next to the one decision set.
#[test]
fn vertex_conflict_of_five_train_stayer_is_forced_winner() {
    let map = ".......\n.......\n.......\n.......\n.......\n";
    let agents = [(2, 2), (1, 2), (2, 1), (2, 3), (3, 2), (0, 5), (2, 5)];
    let ints = [S, D, R, L, U, D, U];
    let fx = Fx::new(map, &agents);
    let mut neg = Negotiation::new(Mode::Train, DEFAULT_MAX_ROUNDS);
    let mut rng = Rng::from_keys(&[5]);
    let rounds = drive(
        &mut neg,
        &fx,
        &ints,
        &onehot(&ints),
        WinnerRule::MaxId,
        &mut rng,
    );
    assert_eq!(rounds.len(), 1);
    let r = &rounds[0];
    assert_eq!(r.sets.len(), 2);
    let five = r.sets[0];
    assert_eq!(five.kind, SetKind::Vertex);
    assert_eq!(five.cell, fx.c(2, 2));
    assert_eq!(five.len, 5);
    assert_eq!(members(&five), vec![0, 1, 2, 3, 4]);
    assert_eq!(
        five.forced,
        Some(0),
        "the stayer (agent 0) is the forced winner"
    );
    let pair = r.sets[1];
    assert_eq!((pair.kind, pair.cell), (SetKind::Vertex, fx.c(1, 5)));
    assert_eq!(members(&pair), vec![5, 6]);
    assert_eq!(pair.forced, None);
    assert_eq!(r.decisions, vec![1], "only the pair needs a decision");
    assert_eq!(r.winners, vec![1]);
    let mut want = fx.pos.clone();
    want[6] = fx.c(1, 5);
    assert_eq!(neg.target, want);
    assert_eq!(neg.intention, vec![S, S, S, S, S, S, U]);
    assert_eq!(report(&neg), [2, 1, 1, 0, 0]);

    // Alone, the forced set is resolved inside next_decisions: nothing to decide.
    let fx = Fx::new(map, &agents[..5]);
    let mut neg = Negotiation::new(Mode::Train, DEFAULT_MAX_ROUNDS);
    let view = fx.view();
    neg.begin(&view, &ints[..5], &onehot(&ints[..5]), &mut rng);
    assert_eq!(neg.next_decisions(&view, &mut rng), 0);
    assert_eq!(neg.phase, Phase::Done);
    assert_eq!(neg.target, fx.pos);
    assert_eq!(neg.intention, vec![S; 5]);
    assert_eq!(report(&neg), [1, 0, 1, 0, 0]);
}

/// Test mode, same five: the stayer is no forced winner. It loses to max-id (agent 4),
/// has nothing left to try (all its mass is on stay) and becomes `fixed`; the
/// movers' only other option is stay. Round 2: the fixed agent is the forced winner
/// of {0, 4}, agent 4 re-samples to stay.
#[test]
fn vertex_conflict_of_five_test_stayer_can_lose() {
    let map = "@.@\n...\n@.@\n";
    let agents = [(1, 1), (0, 1), (1, 0), (1, 2), (2, 1)];
    let ints = [S, D, R, L, U];
    let fx = Fx::new(map, &agents);
    let mut probs = onehot(&ints);
    for i in 1..5 {
        probs[i * NUM_ACTIONS + ints[i] as usize] = 0.9;
        probs[i * NUM_ACTIONS] = 0.1;
    }
    let mut neg = Negotiation::new(Mode::Test, DEFAULT_MAX_ROUNDS);
    let mut rng = Rng::from_keys(&[55]);
    let rounds = drive(&mut neg, &fx, &ints, &probs, WinnerRule::MaxId, &mut rng);
    assert_eq!(rounds.len(), 1);
    let s = rounds[0].sets[0];
    assert_eq!(rounds[0].sets.len(), 1);
    assert_eq!(
        (s.kind, s.cell, s.forced),
        (SetKind::Vertex, fx.c(1, 1), None)
    );
    assert_eq!(members(&s), vec![0, 1, 2, 3, 4]);
    assert_eq!(rounds[0].winners, vec![4]);
    assert_eq!(neg.fixed, vec![true, false, false, false, false]);
    assert_eq!(neg.target, fx.pos);
    assert_eq!(neg.intention, vec![S; 5]);
    assert_eq!(neg.tried[0] & 1, 1, "the stayer's stay counts as tried");
    // sets: the 5-set, then {0 fixed, 4}; 1 decision; 2 rounds; 4 + 1 re-samples
    assert_eq!(report(&neg), [2, 1, 2, 5, 0]);
}

/// Two agents, one stays: training mode forces the stayer; test mode lets the mover
/// win and the stayer re-samples away (the only untried executable action with mass).
#[test]
fn stayer_forced_in_train_resamples_in_test() {
    let map = "...\n...\n...\n";
    let fx = Fx::new(map, &[(1, 1), (1, 0)]);
    let ints = [S, R];
    let probs = [0.5, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
    let mut neg = Negotiation::new(Mode::Train, DEFAULT_MAX_ROUNDS);
    let mut rng = Rng::from_keys(&[2]);
    let view = fx.view();
    neg.begin(&view, &ints, &probs, &mut rng);
    assert_eq!(neg.next_decisions(&view, &mut rng), 0);
    assert_eq!(neg.target, fx.pos);
    assert_eq!(neg.intention, vec![S, S]);
    assert_eq!(report(&neg), [1, 0, 1, 0, 0]);

    let mut neg = Negotiation::new(Mode::Test, DEFAULT_MAX_ROUNDS);
    let rounds = drive(&mut neg, &fx, &ints, &probs, WinnerRule::MaxId, &mut rng);
    assert_eq!(rounds.len(), 1);
    assert_eq!(rounds[0].sets[0].forced, None);
    assert_eq!(members(&rounds[0].sets[0]), vec![0, 1]);
    assert_eq!(rounds[0].winners, vec![1]);
    assert_eq!(neg.target, fx.cells(&[(0, 1), (1, 1)]));
    assert_eq!(neg.intention, vec![U, R]);
    assert_eq!(report(&neg), [1, 1, 1, 1, 0]);
}

// ---------------------------------------------------------------- edges, following

/// A swap in a corridor, training mode: max-id lets agent 1 win the edge set, but
/// agent 0 now stays on the cell 1 wants: round 2 is a forced vertex set, both stay.
#[test]
fn swap_conflict_train() {
    let fx = Fx::new("...\n", &[(0, 0), (0, 1)]);
    let ints = [R, L];
    let mut neg = Negotiation::new(Mode::Train, DEFAULT_MAX_ROUNDS);
    let mut rng = Rng::from_keys(&[3]);
    let rounds = drive(
        &mut neg,
        &fx,
        &ints,
        &onehot(&ints),
        WinnerRule::MaxId,
        &mut rng,
    );
    assert_eq!(rounds.len(), 1);
    let s = rounds[0].sets[0];
    assert_eq!(rounds[0].sets.len(), 1);
    assert_eq!(s.kind, SetKind::Edge);
    assert_eq!(
        s.cell,
        fx.c(0, 1),
        "an edge set's cell is the lower id's target"
    );
    assert_eq!(members(&s), vec![0, 1]);
    assert_eq!(s.forced, None);
    assert_eq!(rounds[0].winners, vec![1]);
    assert_eq!(neg.target, fx.pos);
    assert_eq!(neg.intention, vec![S, S]);
    assert_eq!(report(&neg), [2, 1, 2, 0, 0]);
}

/// A swap in test mode with room: the loser re-samples down, the winner follows into
/// the vacated cell; no second conflict.
#[test]
fn swap_conflict_test_loser_steps_aside() {
    let fx = Fx::new("...\n...\n", &[(0, 0), (0, 1)]);
    let ints = [R, L];
    let probs = [0.0, 0.0, 0.3, 0.0, 0.7, 0.0, 0.0, 0.0, 1.0, 0.0];
    let mut neg = Negotiation::new(Mode::Test, DEFAULT_MAX_ROUNDS);
    let mut rng = Rng::from_keys(&[4]);
    let rounds = drive(&mut neg, &fx, &ints, &probs, WinnerRule::MaxId, &mut rng);
    assert_eq!(rounds.len(), 1);
    assert_eq!(rounds[0].sets[0].kind, SetKind::Edge);
    assert_eq!(neg.target, fx.cells(&[(1, 0), (0, 0)]));
    assert_eq!(neg.intention, vec![D, L]);
    assert_eq!(report(&neg), [1, 1, 1, 1, 0]);
}

/// A swap in a dead-end corridor, test mode: the loser (0) re-samples stay, loses the
/// vertex set of round 2 too (it is not fixed yet), has nothing left and is fixed;
/// round 3 forces it, and agent 1 re-samples stay.
#[test]
fn swap_conflict_test_corridor_exhausts_options() {
    let fx = Fx::new("...\n", &[(0, 0), (0, 1)]);
    let ints = [R, L];
    let probs = [0.3, 0.0, 0.0, 0.0, 0.7, 0.2, 0.0, 0.0, 0.8, 0.0];
    let mut neg = Negotiation::new(Mode::Test, DEFAULT_MAX_ROUNDS);
    let mut rng = Rng::from_keys(&[5]);
    let rounds = drive(&mut neg, &fx, &ints, &probs, WinnerRule::MaxId, &mut rng);
    assert_eq!(rounds.len(), 2);
    assert_eq!(rounds[0].sets[0].kind, SetKind::Edge);
    let v = rounds[1].sets[0];
    assert_eq!(
        (v.kind, v.cell, v.forced),
        (SetKind::Vertex, fx.c(0, 0), None)
    );
    assert_eq!(members(&v), vec![0, 1]);
    assert_eq!(neg.fixed, vec![true, false]);
    assert_eq!(neg.target, fx.pos);
    assert_eq!(neg.intention, vec![S, S]);
    assert_eq!(report(&neg), [3, 2, 3, 3, 0]);
}

/// Following into a vacated cell is allowed (no set), as is a train of three.
#[test]
fn following_is_allowed() {
    for mode in [Mode::Train, Mode::Test] {
        let fx = Fx::new("....\n", &[(0, 1), (0, 0)]);
        let ints = [R, R];
        let mut neg = Negotiation::new(mode, DEFAULT_MAX_ROUNDS);
        let mut rng = Rng::from_keys(&[6]);
        let rounds = drive(
            &mut neg,
            &fx,
            &ints,
            &onehot(&ints),
            WinnerRule::MaxId,
            &mut rng,
        );
        assert!(rounds.is_empty());
        assert!(neg.sets.is_empty());
        assert_eq!(neg.target, fx.cells(&[(0, 2), (0, 1)]));
        assert_eq!(neg.intention, vec![R, R]);
        assert_eq!(report(&neg), [0; 5]);

        let fx = Fx::new("....\n", &[(0, 0), (0, 1), (0, 2)]);
        let ints = [R, R, R];
        let rounds = drive(
            &mut neg,
            &fx,
            &ints,
            &onehot(&ints),
            WinnerRule::MaxId,
            &mut rng,
        );
        assert!(rounds.is_empty());
        assert_eq!(neg.target, fx.cells(&[(0, 1), (0, 2), (0, 3)]));
        assert_eq!(report(&neg), [0; 5]);
    }
}

/// Four agents rotating around a 2x2 block: eq. B1 forbids neither, no set.
#[test]
fn rotation_of_four_is_allowed() {
    for mode in [Mode::Train, Mode::Test] {
        let fx = Fx::new("..\n..\n", &[(0, 0), (0, 1), (1, 1), (1, 0)]);
        let ints = [R, D, L, U];
        let mut neg = Negotiation::new(mode, DEFAULT_MAX_ROUNDS);
        let mut rng = Rng::from_keys(&[7]);
        let rounds = drive(
            &mut neg,
            &fx,
            &ints,
            &onehot(&ints),
            WinnerRule::MaxId,
            &mut rng,
        );
        assert!(rounds.is_empty());
        assert_eq!(neg.target, fx.cells(&[(0, 1), (1, 1), (1, 0), (0, 0)]));
        assert_eq!(neg.intention, ints.to_vec());
        assert_eq!(report(&neg), [0; 5]);
    }
}

// ---------------------------------------------------------------- cascades, fallback

/// Corridor: 0 follows 1, 1 and 2 want the same cell. 2 wins, 1 stays, so 0 now runs
/// into a stayer: a second round. Train: the second set is forced (stayer 1).
#[test]
fn cascade_train_second_round_is_forced() {
    let fx = Fx::new("....\n", &[(0, 0), (0, 1), (0, 3)]);
    let ints = [R, R, L];
    let mut neg = Negotiation::new(Mode::Train, DEFAULT_MAX_ROUNDS);
    let mut rng = Rng::from_keys(&[8]);
    let rounds = drive(
        &mut neg,
        &fx,
        &ints,
        &onehot(&ints),
        WinnerRule::MaxId,
        &mut rng,
    );
    assert_eq!(rounds.len(), 1);
    let s = rounds[0].sets[0];
    assert_eq!((s.kind, s.cell), (SetKind::Vertex, fx.c(0, 2)));
    assert_eq!(members(&s), vec![1, 2]);
    assert_eq!(rounds[0].winners, vec![1]);
    assert_eq!(neg.target, fx.cells(&[(0, 0), (0, 1), (0, 2)]));
    assert_eq!(neg.intention, vec![S, S, L]);
    assert_eq!(report(&neg), [2, 1, 2, 0, 0]);
}

/// Same cascade in test mode: loser 1 re-samples stay (its only other option), so the
/// second round's set {0, 1} is a decision; max-id keeps 1, and 0 re-samples stay.
#[test]
fn cascade_test_second_round_is_a_decision() {
    let fx = Fx::new("....\n", &[(0, 0), (0, 1), (0, 3)]);
    let ints = [R, R, L];
    let probs = [
        0.5, 0.0, 0.0, 0.0, 0.5, //
        0.5, 0.0, 0.0, 0.0, 0.5, //
        0.0, 0.0, 0.0, 1.0, 0.0,
    ];
    let mut neg = Negotiation::new(Mode::Test, DEFAULT_MAX_ROUNDS);
    let mut rng = Rng::from_keys(&[9]);
    let rounds = drive(&mut neg, &fx, &ints, &probs, WinnerRule::MaxId, &mut rng);
    assert_eq!(rounds.len(), 2);
    assert_eq!(members(&rounds[0].sets[0]), vec![1, 2]);
    let s = rounds[1].sets[0];
    assert_eq!(rounds[1].sets.len(), 1);
    assert_eq!(
        (s.kind, s.cell, s.forced),
        (SetKind::Vertex, fx.c(0, 1), None)
    );
    assert_eq!(members(&s), vec![0, 1]);
    assert_eq!(rounds[1].winners, vec![1]);
    assert_eq!(neg.target, fx.cells(&[(0, 0), (0, 1), (0, 2)]));
    assert_eq!(neg.intention, vec![S, S, L]);
    assert_eq!(report(&neg), [2, 2, 2, 2, 0]);
}

/// A cascade that needs three rounds, cut at one: the fallback makes the members of
/// the remaining set stay, then the mover behind them (agent 3) too.
#[test]
fn fallback_at_round_bound_is_collision_free() {
    // ids: 3 . 0 1 . 2 -> 3@(0,0) 0@(0,1) 1@(0,2) 2@(0,4)
    let fx = Fx::new(".....\n", &[(0, 1), (0, 2), (0, 4), (0, 0)]);
    let ints = [R, R, L, R];
    let want = fx.cells(&[(0, 1), (0, 2), (0, 3), (0, 0)]);

    let mut neg = Negotiation::new(Mode::Train, 1);
    let mut rng = Rng::from_keys(&[10]);
    let rounds = drive(
        &mut neg,
        &fx,
        &ints,
        &onehot(&ints),
        WinnerRule::MaxId,
        &mut rng,
    );
    assert_eq!(rounds.len(), 1);
    assert_eq!(members(&rounds[0].sets[0]), vec![1, 2]);
    assert_eq!(neg.target, want);
    assert_eq!(neg.intention, vec![S, S, L, S]);
    assert_eq!(report(&neg), [2, 1, 1, 0, 1]);
    // the set left unresolved at the bound is the one the fallback broke up
    assert_eq!(neg.sets.len(), 1);
    assert_eq!(members(&neg.sets[0]), vec![0, 1]);

    // Unbounded: the same joint move through two forced rounds, no fallback.
    let mut neg = Negotiation::new(Mode::Train, DEFAULT_MAX_ROUNDS);
    drive(
        &mut neg,
        &fx,
        &ints,
        &onehot(&ints),
        WinnerRule::MaxId,
        &mut rng,
    );
    assert_eq!(neg.target, want);
    assert_eq!(report(&neg), [3, 1, 3, 0, 0]);

    // Test mode, bound 1, on a swap: fallback leaves both in place.
    let fx = Fx::new("...\n", &[(0, 0), (0, 1)]);
    let probs = [0.3, 0.0, 0.0, 0.0, 0.7, 0.2, 0.0, 0.0, 0.8, 0.0];
    let mut neg = Negotiation::new(Mode::Test, 1);
    drive(&mut neg, &fx, &[R, L], &probs, WinnerRule::MaxId, &mut rng);
    assert_eq!(neg.target, fx.pos);
    assert_eq!(neg.report.fallbacks, 1);
    assert_eq!(neg.report.rounds, 1);
}

// ---------------------------------------------------------------- re-sampling

/// Test mode: a loser picks only executable, untried actions. In a dead end with mass
/// on walls, on the tried move and on the one open move, the open move is the only
/// choice whatever the generator; with no mass left it stays, `fixed`.
#[test]
fn resample_picks_only_executable_untried_actions() {
    // agent 0 at (1,1): up (0,1) and down (2,1) open, left/right walls
    let map = "...\n@.@\n@.@\n";
    for seed in 0..50u64 {
        let fx = Fx::new(map, &[(1, 1), (0, 0)]);
        let ints = [U, R];
        // agent 0: tried up, walls left/right, stay 0 mass: only down can be drawn
        let probs = [0.0, 0.5, 0.1, 0.2, 0.2, 0.0, 0.0, 0.0, 0.0, 1.0];
        let mut neg = Negotiation::new(Mode::Test, DEFAULT_MAX_ROUNDS);
        let mut rng = Rng::from_keys(&[seed]);
        let rounds = drive(&mut neg, &fx, &ints, &probs, WinnerRule::MaxId, &mut rng);
        assert_eq!(rounds.len(), 1);
        assert_eq!(members(&rounds[0].sets[0]), vec![0, 1]);
        assert_eq!(neg.intention, vec![D, R], "seed {seed}");
        assert_eq!(neg.target, fx.cells(&[(2, 1), (0, 1)]));
        assert_eq!(neg.tried[0], 1 << U);
        assert_eq!(neg.resamples, vec![1, 0]);
        assert!(!neg.fixed[0]);
        assert_eq!(report(&neg), [1, 1, 1, 1, 0]);

        // no mass on any untried executable action: stays and is fixed
        let probs = [0.0, 0.6, 0.0, 0.2, 0.2, 0.0, 0.0, 0.0, 0.0, 1.0];
        drive(&mut neg, &fx, &ints, &probs, WinnerRule::MaxId, &mut rng);
        assert_eq!(neg.intention, vec![S, R]);
        assert_eq!(neg.target, fx.cells(&[(1, 1), (0, 1)]));
        assert_eq!(neg.fixed, vec![true, false]);
    }
}

/// Re-sampling renormalizes the mass of the allowed actions: stay 0.1 and down 0.3
/// allowed (left/right are walls with 0.4 + 0.1, up is tried) -> down 3/4 of the time.
#[test]
fn resample_renormalizes_mass() {
    let map = "...\n@.@\n@.@\n";
    let fx = Fx::new(map, &[(1, 1), (0, 0)]);
    let ints = [U, R];
    let probs = [0.1, 0.1, 0.3, 0.4, 0.1, 0.0, 0.0, 0.0, 0.0, 1.0];
    let mut neg = Negotiation::new(Mode::Test, DEFAULT_MAX_ROUNDS);
    let trials = 4000;
    let mut down = 0;
    for seed in 0..trials {
        let mut rng = Rng::from_keys(&[99, seed]);
        drive(&mut neg, &fx, &ints, &probs, WinnerRule::MaxId, &mut rng);
        match neg.intention[0] {
            D => down += 1,
            S => {}
            a => panic!("re-sampled a forbidden action {a}"),
        }
    }
    let share = down as f64 / trials as f64;
    assert!(
        (share - 0.75).abs() < 0.03,
        "down share {share}, expected 0.75"
    );
}

/// Re-samples per agent are bounded: after MAX_RESAMPLES the agent is fixed.
#[test]
fn resamples_are_bounded() {
    use dpcn_core::negotiate::MAX_RESAMPLES;
    // A swap where both keep re-sampling as long as possible: open map, loser tries
    // everything; whatever happens, the loop ends and no agent exceeds the bound + 1.
    let fx = Fx::new("....\n....\n....\n", &[(1, 1), (1, 2), (0, 1), (2, 2)]);
    let ints = [R, L, D, U];
    let probs = vec![0.2f32; 4 * NUM_ACTIONS];
    for seed in 0..200 {
        for rule in [WinnerRule::MaxId, WinnerRule::Random, WinnerRule::Hr] {
            let mut neg = Negotiation::new(Mode::Test, 1000);
            let mut rng = Rng::from_keys(&[seed]);
            drive(&mut neg, &fx, &ints, &probs, rule, &mut rng);
            assert!(neg.resamples.iter().all(|&r| r <= MAX_RESAMPLES + 1));
            assert_eq!(
                neg.report.resamples,
                neg.resamples.iter().map(|&r| r as u32).sum::<u32>()
            );
            assert_eq!(neg.report.fallbacks, 0);
        }
    }
}

// ---------------------------------------------------------------- invalid intentions

/// Into the map edge and into an obstacle: training mode turns them into stay (the
/// original intention is kept, for the collision reward); test mode re-samples them.
#[test]
fn invalid_intentions() {
    let map = "..\n.@\n";
    // agent 0 at (0,0) goes up (off the map); agent 1 at (0,1) goes down (obstacle)
    let fx = Fx::new(map, &[(0, 0), (0, 1)]);
    let ints = [U, D];
    let probs = [
        0.0, 0.5, 0.5, 0.0, 0.0, // 0: only down is executable with mass
        0.0, 0.0, 0.5, 0.0, 0.5, // 1: right is off the map, down blocked: nothing
    ];
    let mut rng = Rng::from_keys(&[11]);
    let mut neg = Negotiation::new(Mode::Train, DEFAULT_MAX_ROUNDS);
    let rounds = drive(&mut neg, &fx, &ints, &probs, WinnerRule::MaxId, &mut rng);
    assert!(rounds.is_empty());
    assert_eq!(neg.original, vec![U, D]);
    assert_eq!(neg.intention, vec![S, S]);
    assert_eq!(neg.target, fx.pos);
    assert_eq!(report(&neg), [0; 5]);

    let mut neg = Negotiation::new(Mode::Test, DEFAULT_MAX_ROUNDS);
    let rounds = drive(&mut neg, &fx, &ints, &probs, WinnerRule::MaxId, &mut rng);
    assert!(rounds.is_empty());
    assert_eq!(neg.original, vec![U, D]);
    assert_eq!(neg.intention, vec![D, S]);
    assert_eq!(neg.target, fx.cells(&[(1, 0), (0, 1)]));
    assert_eq!(neg.fixed, vec![false, true]);
    assert_eq!(neg.tried, vec![1 << U, 1 << D]);
    assert_eq!(report(&neg), [0, 0, 0, 2, 0]);
}

/// A re-sampled invalid intention can itself conflict and is negotiated like any other.
#[test]
fn resampled_invalid_intention_enters_negotiation() {
    // agent 0 at (0,0) tries up (off map), re-samples right into (0,1), which agent 1
    // at (0,2) also wants (left)
    let fx = Fx::new("...\n", &[(0, 0), (0, 2)]);
    let ints = [U, L];
    let probs = [0.0, 0.5, 0.0, 0.0, 0.5, 0.5, 0.0, 0.0, 0.5, 0.0];
    let mut neg = Negotiation::new(Mode::Test, DEFAULT_MAX_ROUNDS);
    let mut rng = Rng::from_keys(&[12]);
    let rounds = drive(&mut neg, &fx, &ints, &probs, WinnerRule::MaxId, &mut rng);
    assert_eq!(rounds.len(), 1);
    assert_eq!(rounds[0].sets[0].cell, fx.c(0, 1));
    assert_eq!(members(&rounds[0].sets[0]), vec![0, 1]);
    // 0 loses again: tried {up, right}, stay has mass 0, left off map: fixed
    assert_eq!(neg.intention, vec![S, L]);
    assert_eq!(neg.fixed, vec![true, false]);
    assert_eq!(report(&neg), [1, 1, 1, 2, 0]);
}

// ---------------------------------------------------------------- winner rules

#[test]
fn max_id_picks_highest_id() {
    let fx = Fx::new(OPEN5, &[(2, 1), (1, 2), (2, 3)]);
    let view = fx.view();
    let mut neg = Negotiation::new(Mode::Train, DEFAULT_MAX_ROUNDS);
    let mut rng = Rng::from_keys(&[13]);
    let ints = [R, D, L];
    neg.begin(&view, &ints, &onehot(&ints), &mut rng);
    assert_eq!(neg.next_decisions(&view, &mut rng), 1);
    let set = neg.sets[0];
    assert_eq!(builtin_winner(WinnerRule::MaxId, &set, &view, &mut rng), 2);
    assert_eq!(set.members()[2], 2);
}

/// HR = agents in view (itself included) / Euclidean distance to the goal.
#[test]
fn hr_more_agents_in_view_wins() {
    // 0 at (2,1) and 1 at (2,3) want (2,2); agent 2 at (1,0) stays, in 0's view only;
    // both goals at distance 3.
    let fx = Fx::new(OPEN5, &[(2, 1), (2, 3), (1, 0)]).with_goals(&[(2, 4), (2, 0), (4, 4)]);
    let view = fx.view();
    assert_eq!(view.agents_in_view(0), 2);
    assert_eq!(view.agents_in_view(1), 1);
    assert!((view.hr_score(0) - 2.0 / 3.0).abs() < 1e-12);
    let ints = [R, L, S];
    let mut neg = Negotiation::new(Mode::Train, DEFAULT_MAX_ROUNDS);
    let mut rng = Rng::from_keys(&[14]);
    let rounds = drive(
        &mut neg,
        &fx,
        &ints,
        &onehot(&ints),
        WinnerRule::Hr,
        &mut rng,
    );
    assert_eq!(rounds.len(), 1);
    assert_eq!(members(&rounds[0].sets[0]), vec![0, 1]);
    assert_eq!(
        rounds[0].winners,
        vec![0],
        "more agents in view beats the higher id"
    );
    assert_eq!(neg.target, fx.cells(&[(2, 2), (2, 3), (1, 0)]));
    assert_eq!(neg.intention, vec![R, S, S]);
}

#[test]
fn hr_closer_goal_wins_and_ties_go_to_higher_id() {
    // 0's goal at distance 2, 1's at sqrt(5): 0 wins despite its lower id
    let fx = Fx::new(OPEN5, &[(2, 1), (2, 3)]).with_goals(&[(0, 1), (4, 4)]);
    let ints = [R, L];
    let mut neg = Negotiation::new(Mode::Train, DEFAULT_MAX_ROUNDS);
    let mut rng = Rng::from_keys(&[15]);
    let rounds = drive(
        &mut neg,
        &fx,
        &ints,
        &onehot(&ints),
        WinnerRule::Hr,
        &mut rng,
    );
    assert_eq!(rounds[0].winners, vec![0]);
    assert_eq!(neg.target, fx.cells(&[(2, 2), (2, 3)]));

    // mirror-image goals: equal scores, the higher id wins
    let fx = Fx::new(OPEN5, &[(2, 1), (2, 3)]).with_goals(&[(2, 4), (2, 0)]);
    let rounds = drive(
        &mut neg,
        &fx,
        &ints,
        &onehot(&ints),
        WinnerRule::Hr,
        &mut rng,
    );
    assert_eq!(rounds[0].winners, vec![1]);
    assert_eq!(neg.target, fx.cells(&[(2, 1), (2, 2)]));
}

/// On goal counts as infinite: it beats any finite score; two on goal tie and the
/// higher id of them wins (not the highest id of the set).
#[test]
fn hr_on_goal_beats_everything() {
    // test mode so that the stayer on its goal is not forced; 4 movers, crowded views
    let agents = [(2, 2), (2, 1), (2, 3), (1, 2), (3, 2), (1, 1), (3, 3)];
    let fx = Fx::new(OPEN5, &agents).with_goals(&[
        (2, 2),
        (2, 0),
        (2, 4),
        (1, 3),
        (3, 1),
        (1, 1),
        (3, 3),
    ]);
    let view = fx.view();
    assert!(view.hr_score(0).is_infinite());
    let ints = [S, R, L, D, U, S, S];
    let mut probs = onehot(&ints);
    probs[0] = 0.0; // agent 0 would re-sample up if it lost
    probs[1] = 1.0;
    let mut neg = Negotiation::new(Mode::Test, DEFAULT_MAX_ROUNDS);
    let mut rng = Rng::from_keys(&[16]);
    neg.begin(&view, &ints, &probs, &mut rng);
    assert_eq!(neg.next_decisions(&view, &mut rng), 1);
    let set = neg.sets[neg.decisions[0] as usize];
    assert_eq!(set.members(), &[0, 1, 2, 3, 4]);
    assert_eq!(set.forced, None);
    assert_eq!(builtin_winner(WinnerRule::Hr, &set, &view, &mut rng), 0);

    // two movers on their goals (0 and 1) and a crowded third (2): 1 wins
    let agents = [(2, 1), (2, 3), (1, 2), (1, 1), (1, 3), (0, 2)];
    let fx = Fx::new(OPEN5, &agents).with_goals(&[(2, 1), (2, 3), (4, 2), (1, 1), (1, 3), (0, 2)]);
    let ints = [R, L, D, S, S, S];
    let rounds = drive(
        &mut neg,
        &fx,
        &ints,
        &onehot(&ints),
        WinnerRule::Hr,
        &mut rng,
    );
    assert_eq!(members(&rounds[0].sets[0]), vec![0, 1, 2]);
    assert!(fx.view().hr_score(2).is_finite());
    assert_eq!(fx.view().agents_in_view(2), 6);
    assert_eq!(rounds[0].winners, vec![1]);
}

/// Random winners are reproducible for the same generator and cover every member.
#[test]
fn random_rule_is_reproducible() {
    let fx = Fx::new(OPEN5, &[(2, 1), (2, 3), (1, 2), (3, 2)]);
    let ints = [R, L, D, U];
    let mut seen = [0usize; 4];
    for seed in 0..64u64 {
        let mut a = Negotiation::new(Mode::Train, DEFAULT_MAX_ROUNDS);
        let mut b = Negotiation::new(Mode::Train, DEFAULT_MAX_ROUNDS);
        let ra = drive(
            &mut a,
            &fx,
            &ints,
            &onehot(&ints),
            WinnerRule::Random,
            &mut Rng::from_keys(&[seed]),
        );
        let rb = drive(
            &mut b,
            &fx,
            &ints,
            &onehot(&ints),
            WinnerRule::Random,
            &mut Rng::from_keys(&[seed]),
        );
        assert_eq!(ra[0].winners, rb[0].winners);
        assert_eq!(a.target, b.target);
        let w = ra[0].winners[0] as usize;
        assert_eq!(a.target[w], fx.c(2, 2));
        seen[w] += 1;

        let set = ra[0].sets[0];
        let mut r1 = Rng::from_keys(&[seed, 1]);
        let mut r2 = r1.clone();
        let w1: Vec<u8> = (0..8)
            .map(|_| builtin_winner(WinnerRule::Random, &set, &fx.view(), &mut r1))
            .collect();
        let w2: Vec<u8> = (0..8)
            .map(|_| builtin_winner(WinnerRule::Random, &set, &fx.view(), &mut r2))
            .collect();
        assert_eq!(w1, w2);
        assert!(w1.iter().all(|&w| w < 4));
    }
    assert!(
        seen.iter().all(|&c| c > 0),
        "every member should win sometimes: {seen:?}"
    );
}

/// `Negotiation::run` (the whole negotiation inside Rust) equals the round-by-round
/// drive with the same rule and generator.
#[test]
fn run_equals_round_by_round() {
    let fx = Fx::new(
        ".....\n.....\n",
        &[(0, 1), (0, 2), (0, 4), (0, 0), (1, 2), (1, 3)],
    );
    let ints = [R, R, L, R, U, L];
    let probs = vec![0.2f32; 6 * NUM_ACTIONS];
    for mode in [Mode::Train, Mode::Test] {
        for rule in [WinnerRule::MaxId, WinnerRule::Hr, WinnerRule::Random] {
            for seed in 0..20 {
                let mut a = Negotiation::new(mode, 3);
                let mut ra = Rng::from_keys(&[seed]);
                drive(&mut a, &fx, &ints, &probs, rule, &mut ra);
                let mut b = Negotiation::new(mode, 3);
                let mut rb = Rng::from_keys(&[seed]);
                let view = fx.view();
                b.begin(&view, &ints, &probs, &mut rb);
                b.run(rule, &view, &mut rb);
                assert_eq!(b.phase, Phase::Done);
                assert_eq!(
                    (a.target.clone(), a.intention.clone()),
                    (b.target.clone(), b.intention.clone())
                );
                assert_eq!(a.report, b.report);
                assert_eq!(ra.next_u64(), rb.next_u64(), "generators diverged");
            }
        }
    }
}

// ---------------------------------------------------------------- apply_winners errors

#[test]
fn apply_winners_errors_name_winners() {
    let fx = Fx::new(OPEN5, &[(2, 1), (2, 3), (0, 0), (0, 2)]);
    let ints = [R, L, R, L];
    let view = fx.view();
    let mut neg = Negotiation::new(Mode::Train, DEFAULT_MAX_ROUNDS);
    let mut rng = Rng::from_keys(&[17]);

    // nothing pending yet
    neg.begin(&view, &ints, &onehot(&ints), &mut rng);
    let e = neg.apply_winners(&[0, 0], &view, &mut rng).unwrap_err();
    assert!(e.to_string().contains("winners"), "{e}");

    assert_eq!(neg.next_decisions(&view, &mut rng), 2);
    // wrong count
    for bad in [&[][..], &[0][..], &[0, 0, 0][..]] {
        let e = neg.apply_winners(bad, &view, &mut rng).unwrap_err();
        match &e {
            Error::Shape {
                name,
                expected,
                actual,
            } => {
                assert_eq!(name, "winners");
                assert_eq!((*expected, *actual), (2, bad.len()));
            }
            other => panic!("expected a Shape error, got {other:?}"),
        }
        assert!(e.to_string().contains("winners"), "{e}");
    }
    // index >= set size (sets have 2 members)
    let e = neg.apply_winners(&[0, 2], &view, &mut rng).unwrap_err();
    match &e {
        Error::Value { name, index, .. } => {
            assert_eq!(name, "winners");
            assert_eq!(*index, 1);
        }
        other => panic!("expected a Value error, got {other:?}"),
    }
    assert!(e.to_string().contains("winners"), "{e}");
    let e = neg.apply_winners(&[5, 0], &view, &mut rng).unwrap_err();
    assert!(
        matches!(&e, Error::Value { name, index: 0, .. } if name == "winners"),
        "{e:?}"
    );

    // errors change nothing: the round is still pending and accepts valid winners
    assert_eq!(neg.phase, Phase::Pending);
    assert_eq!(neg.report.rounds, 0);
    neg.apply_winners(&[0, 1], &view, &mut rng).unwrap();
    assert_eq!(neg.next_decisions(&view, &mut rng), 0);
    assert_eq!(neg.target, fx.cells(&[(2, 2), (2, 3), (0, 0), (0, 1)]));
}

#[test]
fn first_round_sets_are_the_negotiations_first_round_without_starting_one() {
    // Agent 5's intention leads off the map: it stays, as in training mode, so agent 0
    // moving onto its cell forms a set with it (forced: the stayer); agents 1 and 2 want
    // one cell, agents 3 and 4 swap.
    let fx = Fx::new(
        "....\n....\n",
        &[(0, 0), (0, 2), (1, 1), (1, 2), (1, 3), (1, 0)],
    );
    let intentions = [D, L, U, R, L, L];
    let view = fx.view();
    let mut scratch = Negotiation::default();
    let sets = scratch.first_round_sets(&view, &intentions).to_vec();
    let members: Vec<(SetKind, Vec<u32>, Option<u8>)> = sets
        .iter()
        .map(|s| (s.kind, s.members().to_vec(), s.forced))
        .collect();
    assert_eq!(
        members,
        vec![
            (SetKind::Vertex, vec![1, 2], None),
            (SetKind::Vertex, vec![0, 5], Some(1)),
            (SetKind::Edge, vec![3, 4], None),
        ]
    );
    assert_eq!(sets[0].cell, fx.c(0, 1));
    // The same sets as the first round of a training-mode negotiation.
    let mut neg = Negotiation::new(Mode::Train, DEFAULT_MAX_ROUNDS);
    let mut rng = Rng::from_keys(&[1]);
    neg.begin(&view, &intentions, &onehot(&intentions), &mut rng);
    assert_eq!(neg.next_decisions(&view, &mut rng), 2);
    assert_eq!(neg.sets, sets);
    // Reused: a call with no conflict forms no set.
    assert!(scratch.first_round_sets(&view, &[S; 6]).is_empty());
}
