//! Whole-system invariants through `World`, `rollout` and `metrics`: determinism over
//! thread counts, no executed collision (checked on whole trajectories), equality of the
//! round-by-round (Python-style), in-Rust and fused paths, and Table A1 rewards.

use std::sync::Arc;

use dpcn_core::grid::{Cell, Grid, NUM_ACTIONS};
use dpcn_core::instance::{parse_source, Instance, InstanceSource};
use dpcn_core::metrics::{validate_solution, EpisodeRecord};
use dpcn_core::negotiate::{Mode, WinnerRule};
use dpcn_core::obs::VEC_LEN;
use dpcn_core::reward::{COLLISION, MOVE, STAY_OFF_GOAL, STAY_ON_GOAL};
use dpcn_core::rng::Rng;
use dpcn_core::rollout::{run, RolloutOptions};
use dpcn_core::world::{BuiltinPolicy, World, WorldConfig};

const RULES: [WinnerRule; 3] = [WinnerRule::MaxId, WinnerRule::Hr, WinnerRule::Random];
const MODES: [Mode; 2] = [Mode::Train, Mode::Test];

fn config(mode: Mode, max_rounds: u32, max_steps: u32) -> WorldConfig {
    WorldConfig {
        mode,
        max_rounds,
        max_steps,
        ..Default::default()
    }
}

fn world(spec: &str, agents: usize, envs: usize, cfg: WorldConfig, threads: usize) -> World {
    let src = parse_source(spec, agents).unwrap();
    World::new(cfg, vec![src; envs], threads).unwrap()
}

/// Records equal field by field, the f64 reward bit for bit.
fn assert_same_records(a: &[EpisodeRecord], b: &[EpisodeRecord], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: record counts");
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x, y, "{what}");
        assert_eq!(
            x.reward.to_bits(),
            y.reward.to_bits(),
            "{what}: reward bits"
        );
    }
}

fn any_active(w: &World) -> bool {
    w.envs.iter().any(|e| e.active)
}

// ---------------------------------------------------------------- determinism

#[test]
fn same_seed_same_records_for_any_thread_count() {
    for mode in MODES {
        for rule in RULES {
            let opt = RolloutOptions {
                seed: 7,
                episodes: 12,
                policy: BuiltinPolicy::Greedy,
                winner: rule,
                sample: true,
                observe: true,
            };
            let cfg = config(mode, 16, 256);
            let mut w1 = world("random:20x20:0.3", 16, 6, cfg.clone(), 1);
            let mut w2 = world("random:20x20:0.3", 16, 6, cfg.clone(), 2);
            assert_eq!((w1.threads(), w2.threads()), (1, 2));
            let a = run(&mut w1, &opt).unwrap().records;
            let b = run(&mut w2, &opt).unwrap().records;
            let what = format!("{mode:?} {rule:?}");
            assert_eq!(a.len(), 12, "{what}");
            assert_eq!(
                a.iter().map(|r| r.episode).collect::<Vec<_>>(),
                (0..12).collect::<Vec<_>>()
            );
            assert!(a.iter().all(|r| r.env == (r.episode % 6) as u32));
            assert_same_records(&a, &b, &what);
            // the same world run again gives the same records
            let c = run(&mut w2, &opt).unwrap().records;
            assert_same_records(&a, &c, &format!("{what} rerun"));
            // negotiation was exercised, and nothing collided
            assert!(a.iter().map(|r| r.conflict_sets).sum::<u64>() > 0, "{what}");
            assert!(a.iter().all(|r| r.collisions == 0), "{what}");
            // a different seed gives different records
            let other = RolloutOptions { seed: 8, ..opt };
            let d = run(&mut w1, &other).unwrap().records;
            assert_ne!(a, d, "{what}: seeds 7 and 8 gave the same records");
        }
    }
}

// ---------------------------------------------------------------- no collision

/// How winners are picked in the step-by-step drive.
#[derive(Debug, Clone, Copy)]
enum Winners {
    /// `World::negotiate` with a fixed rule.
    Rule(WinnerRule),
    /// Round by round through `conflict_sets` / `resolve`, winners drawn by the test
    /// (as PNSE would hand them in).
    External,
}

/// Drive a one-env world step by step (no autoreset), return the trajectory of cells
/// and the finished record.
fn trajectory(w: &mut World, seed: u64, winners: Winners) -> (Vec<Vec<Cell>>, EpisodeRecord) {
    w.reset(seed, Some(1)).unwrap();
    let n = w.num_agents();
    assert_eq!(w.num_envs(), 1);
    let mut probs = vec![0.0f32; n * NUM_ACTIONS];
    let mut rewards = vec![0.0f32; n];
    let mut dones = vec![0u8; 1];
    let mut pos = vec![0i32; n * 2];
    let (mut se, mut sm, mut sk, mut sc) = (vec![0; n], vec![0; n * 5], vec![0; n], vec![0; n]);
    let mut win = vec![0i32; n];
    let mut ext = Rng::from_keys(&[seed, 4242]);
    let cells = |w: &World, pos: &mut [i32]| -> Vec<Cell> {
        w.positions(pos).unwrap();
        let g = &w.envs[0].state.grid;
        pos.chunks(2)
            .map(|rc| g.cell(rc[0] as usize, rc[1] as usize))
            .collect()
    };
    let mut paths = vec![cells(w, &mut pos)];
    assert_eq!(paths[0], w.envs[0].state.starts);
    loop {
        w.greedy_probs(&mut probs).unwrap();
        w.intend(&probs, true).unwrap();
        match winners {
            Winners::Rule(rule) => {
                w.negotiate(rule).unwrap();
            }
            Winners::External => loop {
                let k = w.conflict_sets(&mut se, &mut sm, &mut sk, &mut sc).unwrap();
                if k == 0 {
                    break;
                }
                for s in 0..k {
                    let len = sm[s * 5..s * 5 + 5].iter().filter(|&&m| m >= 0).count();
                    assert!((2..=5).contains(&len));
                    win[s] = ext.below(len as u64) as i32;
                }
                w.resolve(&win[..k]).unwrap();
            },
        }
        w.step(Some(&mut rewards), &mut dones, false).unwrap();
        paths.push(cells(w, &mut pos));
        // the occupancy map stays the inverse of the positions
        let env = &w.envs[0];
        let mut occupied = 0;
        for (c, &a) in env.state.occ.iter().enumerate() {
            if a != u32::MAX {
                assert_eq!(env.state.pos[a as usize] as usize, c);
                occupied += 1;
            }
        }
        assert_eq!(occupied, n);
        if dones[0] == 1 {
            break;
        }
    }
    let recs = w.take_episodes();
    assert_eq!(recs.len(), 1);
    (paths, recs[0])
}

/// Property: over 30 seeds x both modes x every rule (and externally chosen winners),
/// on dense small maps with many agents and a tight round bound (so the fallback
/// runs too), every executed trajectory passes the feasibility checker and every
/// record counts 0 collisions.
#[test]
fn no_executed_collision_property() {
    let mut fallbacks = [0u64; 2];
    let mut resamples = 0u64;
    let all = [
        Winners::Rule(WinnerRule::MaxId),
        Winners::Rule(WinnerRule::Hr),
        Winners::Rule(WinnerRule::Random),
        Winners::External,
    ];
    for (m, mode) in MODES.into_iter().enumerate() {
        for winners in all {
            let max_rounds = 2;
            let mut w = world("random:12x12:0.3", 40, 1, config(mode, max_rounds, 40), 1);
            for seed in 0..30 {
                let (paths, rec) = trajectory(&mut w, seed, winners);
                let env = &w.envs[0];
                let goals = if rec.solved {
                    Some(&env.state.goals[..])
                } else {
                    None
                };
                if let Err(e) = validate_solution(&env.state.grid, &env.state.starts, goals, &paths)
                {
                    panic!("{mode:?} {winners:?} seed {seed}: {e}");
                }
                assert_eq!(rec.collisions, 0, "{mode:?} {winners:?} seed {seed}");
                assert_eq!(rec.steps as usize, paths.len() - 1);
                let moved: u64 = paths
                    .windows(2)
                    .map(|p| p[0].iter().zip(&p[1]).filter(|(a, b)| a != b).count() as u64)
                    .sum();
                assert_eq!(rec.moves, moved, "TM counts executed moves");
                let last = paths.last().unwrap();
                let on_goal = last
                    .iter()
                    .zip(&env.state.goals)
                    .filter(|(p, g)| p == g)
                    .count();
                assert_eq!(
                    rec.on_goal as usize, on_goal,
                    "on_goal at the episode's end"
                );
                if rec.solved {
                    assert_eq!(on_goal, rec.agents as usize);
                }
                fallbacks[m] += rec.fallbacks;
                if mode == Mode::Test {
                    resamples += rec.resamples;
                } else {
                    assert_eq!(rec.resamples, 0, "training mode never re-samples");
                }
            }
        }
    }
    assert!(
        fallbacks[0] > 0,
        "no fallback in training mode: tighten the scene"
    );
    assert!(
        fallbacks[1] > 0,
        "no fallback in test mode: tighten the scene"
    );
    assert!(resamples > 0);
}

// ---------------------------------------------------------------- path equality

/// Run a budget of episodes through `World` with autoreset, negotiating either with
/// `World::negotiate` or round by round.
fn world_records(
    w: &mut World,
    seed: u64,
    episodes: u64,
    rule: WinnerRule,
    rounds: bool,
    with_rewards: bool,
) -> Vec<EpisodeRecord> {
    w.reset(seed, Some(episodes)).unwrap();
    let n = w.num_agents();
    let mut probs = vec![0.0f32; n * NUM_ACTIONS];
    let mut rewards = vec![0.0f32; n];
    let mut dones = vec![0u8; w.num_envs()];
    let (mut se, mut sm, mut sk, mut sc) = (vec![0; n], vec![0; n * 5], vec![0; n], vec![0; n]);
    let mut win = vec![0i32; n];
    let mut steps = 0;
    while any_active(w) {
        w.greedy_probs(&mut probs).unwrap();
        w.intend(&probs, true).unwrap();
        if rounds {
            loop {
                let k = w.conflict_sets(&mut se, &mut sm, &mut sk, &mut sc).unwrap();
                if k == 0 {
                    break;
                }
                w.builtin_winners(rule, &mut win[..k]).unwrap();
                w.resolve(&win[..k]).unwrap();
            }
        } else {
            w.negotiate(rule).unwrap();
        }
        let r = if with_rewards {
            Some(&mut rewards[..])
        } else {
            None
        };
        w.step(r, &mut dones, true).unwrap();
        steps += 1;
        assert!(steps < 100_000);
    }
    w.take_episodes()
}

/// The Python-style round-by-round path, `World::negotiate` and `rollout::run` give
/// the same records for the same seed.
#[test]
fn round_by_round_equals_negotiate_equals_rollout() {
    for mode in MODES {
        for rule in RULES {
            let what = format!("{mode:?} {rule:?}");
            let cfg = config(mode, 3, 96);
            let mut w = world("random:16x16:0.3", 24, 3, cfg, 2);
            let a = world_records(&mut w, 11, 7, rule, true, true);
            let b = world_records(&mut w, 11, 7, rule, false, true);
            let b0 = world_records(&mut w, 11, 7, rule, false, false);
            let opt = RolloutOptions {
                seed: 11,
                episodes: 7,
                policy: BuiltinPolicy::Greedy,
                winner: rule,
                sample: true,
                observe: false,
            };
            let c = run(&mut w, &opt).unwrap().records;
            assert_eq!(a.len(), 7, "{what}");
            assert!(a.iter().map(|r| r.decisions).sum::<u64>() > 0, "{what}");
            assert!(
                a.iter().all(|r| r.reward != 0.0),
                "{what}: rewards were computed"
            );
            assert!(
                b0.iter().all(|r| r.reward == 0.0),
                "{what}: no rewards asked"
            );
            assert_same_records(&a, &b, &format!("{what}: rounds vs negotiate"));
            // asking for rewards changes nothing but the reward sum
            let zeroed: Vec<_> = b
                .iter()
                .map(|r| EpisodeRecord { reward: 0.0, ..*r })
                .collect();
            assert_same_records(&zeroed, &b0, &format!("{what}: with vs without rewards"));
            // rollout::run computes no rewards (record.reward stays 0)
            assert_same_records(&b0, &c, &format!("{what}: negotiate vs rollout"));
        }
    }
}

/// `step_fused` gives the same rewards, dones, observations, vectors and records as
/// the separate calls (greedy_probs, intend, negotiate, step, observe).
#[test]
fn step_fused_equals_separate_calls() {
    for mode in MODES {
        for rule in RULES {
            for budget in [Some(7u64), None] {
                let what = format!("{mode:?} {rule:?} {budget:?}");
                let cfg = config(mode, 4, 64);
                let mut a = world("random:16x16:0.3", 20, 3, cfg.clone(), 2);
                let mut b = world("random:16x16:0.3", 20, 3, cfg, 1);
                a.reset(5, budget).unwrap();
                b.reset(5, budget).unwrap();
                let n = a.num_agents();
                let per = a.obs_len();
                let (mut oa, mut va) = (vec![0.0f32; n * per], vec![0.0f32; n * VEC_LEN]);
                let (mut ob, mut vb) = (vec![0.0f32; n * per], vec![0.0f32; n * VEC_LEN]);
                let (mut pa, mut pb) =
                    (vec![0.0f32; n * NUM_ACTIONS], vec![0.0f32; n * NUM_ACTIONS]);
                let (mut ra, mut rb) = (vec![0.0f32; n], vec![0.0f32; n]);
                let (mut da, mut db) = (vec![0u8; 3], vec![0u8; 3]);
                a.observe(&mut oa, &mut va).unwrap();
                b.observe(&mut ob, &mut vb).unwrap();
                assert_eq!(oa, ob);
                let mut steps = 0;
                while any_active(&a) && (budget.is_some() || steps < 150) {
                    a.greedy_probs(&mut pa).unwrap();
                    a.intend(&pa, true).unwrap();
                    a.negotiate(rule).unwrap();
                    a.step(Some(&mut ra), &mut da, true).unwrap();
                    a.observe(&mut oa, &mut va).unwrap();

                    b.greedy_probs(&mut pb).unwrap();
                    assert_eq!(pa, pb);
                    b.step_fused(
                        &pb,
                        true,
                        rule,
                        Some(&mut rb),
                        &mut db,
                        &mut ob,
                        &mut vb,
                        true,
                    )
                    .unwrap();
                    steps += 1;
                    assert_eq!(ra, rb, "{what} step {steps}: rewards");
                    assert_eq!(da, db, "{what} step {steps}: dones");
                    for e in 0..3 {
                        assert_eq!(a.envs[e].active, b.envs[e].active);
                        assert_eq!(a.envs[e].state.pos, b.envs[e].state.pos);
                        if !b.envs[e].active {
                            // fused skips the observation of an env that has stopped
                            continue;
                        }
                        let (x, y) = (a.offsets[e], a.offsets[e + 1]);
                        assert_eq!(
                            oa[x * per..y * per],
                            ob[x * per..y * per],
                            "{what} step {steps}: obs"
                        );
                        assert_eq!(
                            va[x * VEC_LEN..y * VEC_LEN],
                            vb[x * VEC_LEN..y * VEC_LEN],
                            "{what} step {steps}: vec"
                        );
                    }
                    if budget.is_none() {
                        assert_eq!(oa, ob);
                        assert_eq!(va, vb);
                    }
                }
                let (ea, eb) = (a.take_episodes(), b.take_episodes());
                if budget.is_some() {
                    assert_eq!(ea.len(), 7, "{what}");
                } else {
                    assert!(!ea.is_empty(), "{what}");
                }
                assert_same_records(&ea, &eb, &what);
            }
        }
    }
}

// ---------------------------------------------------------------- rewards

/// 2x3 map: agent 0 at (0,0) with goal (0,2), agent 1 at (0,2) with goal (0,1). The
/// greedy argmax sends both into (0,1); agent 1 wins (max-id and hr), agent 0 is pushed
/// off and gets the collision reward -2.
#[test]
fn pushed_off_agent_gets_collision_reward() {
    let grid = Grid::from_ascii("...\n...\n").unwrap();
    let c = |r, col| grid.cell(r, col);
    let inst = Instance {
        grid: Arc::new(grid.clone()),
        starts: vec![c(0, 0), c(0, 2)],
        goals: vec![c(0, 2), c(0, 1)],
    };
    for mode in MODES {
        for rule in [WinnerRule::MaxId, WinnerRule::Hr] {
            let cfg = WorldConfig {
                mode,
                greedy_eps: 0.0,
                ..Default::default()
            };
            let src = InstanceSource::List(Arc::new(vec![inst.clone()]));
            let mut w = World::new(cfg, vec![src], 1).unwrap();
            w.reset(0, Some(1)).unwrap();
            let mut probs = vec![0.0f32; 10];
            let mut rw = vec![9.0f32; 2];
            let mut dones = [0u8];
            w.greedy_probs(&mut probs).unwrap();
            assert_eq!(
                probs,
                vec![0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
            );
            w.intend(&probs, false).unwrap();
            w.negotiate(rule).unwrap();
            w.step(Some(&mut rw), &mut dones, false).unwrap();
            let what = format!("{mode:?} {rule:?}");
            assert_eq!(w.envs[0].state.pos, vec![c(0, 0), c(0, 1)], "{what}");
            assert_eq!(rw, vec![COLLISION, MOVE], "{what}");
            assert_eq!(w.envs[0].state.last_reward, rw);
            assert_eq!(w.envs[0].state.last_action, vec![0, 3]);
            // v_i carries the last reward (field 4)
            let mut obs = vec![0.0; 2 * w.obs_len()];
            let mut vec = vec![0.0; 2 * VEC_LEN];
            w.observe(&mut obs, &mut vec).unwrap();
            assert_eq!(vec[4], COLLISION);
            assert_eq!(vec[VEC_LEN + 4], MOVE);

            // hand-set intentions: off the map (collision), stay on goal (0)
            let probs = [0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0];
            w.intend(&probs, false).unwrap();
            w.negotiate(rule).unwrap();
            w.step(Some(&mut rw), &mut dones, false).unwrap();
            // train: replaced by stay; test: re-sampled, but one-hot mass on "up"
            // leaves nothing, so the agent stays (fixed). A collision either way.
            assert_eq!(rw, vec![COLLISION, STAY_ON_GOAL], "{what}");
            assert_eq!(w.envs[0].state.pos, vec![c(0, 0), c(0, 1)]);
            // a plain move and a plain stay off goal
            let probs = [0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0];
            w.intend(&probs, false).unwrap();
            w.negotiate(rule).unwrap();
            w.step(Some(&mut rw), &mut dones, false).unwrap();
            assert_eq!(rw, vec![MOVE, STAY_ON_GOAL], "{what}");
            let probs = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0];
            w.intend(&probs, false).unwrap();
            w.negotiate(rule).unwrap();
            w.step(Some(&mut rw), &mut dones, false).unwrap();
            assert_eq!(rw, vec![STAY_OFF_GOAL, STAY_ON_GOAL], "{what}");
            assert_eq!(w.envs[0].record.collisions, 0);
            let total = (COLLISION + MOVE)
                + (COLLISION + STAY_ON_GOAL)
                + (MOVE + STAY_ON_GOAL)
                + (STAY_OFF_GOAL + STAY_ON_GOAL);
            assert!((w.envs[0].record.reward - total as f64).abs() < 1e-5);
        }
    }
}

/// In test mode a loser that re-samples and moves elsewhere did not execute its
/// intention either: collision reward, though it moved.
#[test]
fn resampled_loser_gets_collision_reward() {
    let grid = Grid::from_ascii("...\n...\n").unwrap();
    let c = |r, col| grid.cell(r, col);
    let inst = Instance {
        grid: Arc::new(grid.clone()),
        starts: vec![c(0, 0), c(0, 2)],
        goals: vec![c(1, 2), c(0, 1)],
    };
    let cfg = WorldConfig {
        mode: Mode::Test,
        greedy_eps: 0.0,
        ..Default::default()
    };
    let mut w = World::new(cfg, vec![InstanceSource::List(Arc::new(vec![inst]))], 1).unwrap();
    w.reset(0, Some(1)).unwrap();
    // agent 0: right (argmax) with down as the alternative; agent 1: left
    let probs = [0.0, 0.0, 0.4, 0.0, 0.6, 0.0, 0.0, 0.0, 1.0, 0.0];
    let mut rw = vec![0.0f32; 2];
    w.intend(&probs, false).unwrap();
    w.negotiate(WinnerRule::MaxId).unwrap();
    w.step(Some(&mut rw), &mut [0u8], false).unwrap();
    assert_eq!(w.envs[0].state.pos, vec![c(1, 0), c(0, 1)]);
    assert_eq!(w.envs[0].state.last_action, vec![2, 3]);
    assert_eq!(rw, vec![COLLISION, MOVE]);
    assert_eq!(w.envs[0].record.resamples, 1);
}

#[test]
fn random_policy_rollouts_are_collision_free_and_deterministic() {
    let opt = RolloutOptions {
        seed: 1,
        episodes: 8,
        policy: BuiltinPolicy::Random,
        winner: WinnerRule::MaxId,
        sample: true,
        observe: true,
    };
    let cfg = config(Mode::Test, 16, 64);
    let a = run(&mut world("random:16x16:0.3", 12, 4, cfg.clone(), 1), &opt).unwrap();
    let b = run(&mut world("random:16x16:0.3", 12, 4, cfg, 2), &opt).unwrap();
    assert_eq!(a.records.len(), 8);
    assert_same_records(&a.records, &b.records, "random policy");
    assert!(a.records.iter().all(|r| r.collisions == 0));
    // uniform actions keep running into each other and the walls
    assert!(a.records.iter().map(|r| r.conflict_sets).sum::<u64>() > 0);
}
