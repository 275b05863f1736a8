//! Lifelong MAPF through `World`: a goal handed out on arrival, throughput counted
//! right on a hand-made case, the goals a pure function of (seed, episode, agent, k)
//! whatever the threads and envs, observations and distance fields that follow the new
//! goal, no executed collision for every planner that runs lifelong, and LaCAM refused.

use std::sync::Arc;

use dpcn_core::dist::bfs;
use dpcn_core::grid::{Cell, Grid, NUM_ACTIONS};
use dpcn_core::instance::{parse_source, Instance, InstanceSource};
use dpcn_core::lifelong::GoalSequences;
use dpcn_core::metrics::summarize;
use dpcn_core::negotiate::WinnerRule;
use dpcn_core::obs::VEC_LEN;
use dpcn_core::rollout::{run, RolloutOptions};
use dpcn_core::world::{BuiltinPolicy, World, WorldConfig};

fn lifelong(max_steps: u32) -> WorldConfig {
    WorldConfig {
        max_steps,
        lifelong: true,
        greedy_eps: 0.0,
        ..Default::default()
    }
}

/// One agent in a 1x4 corridor walking right then left between explicit goals.
fn corridor() -> (Arc<Grid>, InstanceSource) {
    let grid = Arc::new(Grid::from_ascii("....\n").unwrap());
    let inst = Instance {
        grid: grid.clone(),
        starts: vec![0],
        goals: vec![2],
    };
    let seq = GoalSequences::from_lists(&[vec![2, 0, 3]]);
    let src = InstanceSource::Sequenced {
        list: Arc::new(vec![inst]),
        sequences: Arc::new(vec![Arc::new(seq)]),
    };
    (grid, src)
}

/// One timestep with agent 0 taking `action`.
fn step(w: &mut World, action: usize) -> u8 {
    let mut probs = vec![0.0; NUM_ACTIONS];
    probs[action] = 1.0;
    let mut dones = [0u8];
    w.intend(&probs, false).unwrap();
    w.negotiate(WinnerRule::MaxId).unwrap();
    w.step(None, &mut dones, false).unwrap();
    dones[0]
}

#[test]
fn a_goal_is_handed_out_on_arrival_and_throughput_is_goals_per_timestep() {
    let (grid, src) = corridor();
    let mut w = World::new(lifelong(9), vec![src], 1).unwrap();
    w.reset(0, Some(1)).unwrap();
    const R: usize = 4;
    const L: usize = 3;
    // 0 -> 1 -> 2 (goal 0 reached: next goal cell 0), observation and distances follow
    let mut per_step = [9u32];
    assert_eq!(step(&mut w, R), 0);
    w.goals_reached(&mut per_step).unwrap();
    assert_eq!(per_step, [0]);
    assert_eq!(step(&mut w, R), 0);
    w.goals_reached(&mut per_step).unwrap();
    assert_eq!(per_step, [1]);
    let st = &w.envs[0].state;
    assert_eq!((st.pos[0], st.goals[0]), (2, 0));
    assert_eq!(st.goal_rc[0], (0, 0));
    assert_eq!(st.dist.field(0).unwrap(), &bfs(&grid, 0)[..]);
    assert_eq!(w.envs[0].tasks.reached, vec![1]);
    let mut goals = vec![0i32; 2];
    w.goal_cells(&mut goals).unwrap();
    assert_eq!(goals, vec![0, 0]);
    let mut obs = vec![0.0; w.obs_len()];
    let mut vec = vec![0.0; VEC_LEN];
    w.observe(&mut obs, &mut vec).unwrap();
    let mut expect = vec![0.0; VEC_LEN];
    dpcn_core::obs::write_observations(
        &w.envs[0].state.view(3),
        None,
        &mut vec![0.0; w.obs_len()],
        &mut expect,
    );
    assert_eq!(vec, expect);
    // 2 -> 1 -> 0 (goal 1 reached: next 3), then 0 -> 1 -> 2 -> 3 (goal 2: cycles to 2)
    for a in [L, L, R, R, R] {
        step(&mut w, a);
    }
    assert_eq!(w.envs[0].state.goals[0], 2);
    assert_eq!(w.envs[0].tasks.reached, vec![3]);
    // standing still: no goal; the horizon ends the episode, never "solved"
    assert_eq!(step(&mut w, 0), 0);
    assert_eq!(step(&mut w, 0), 1);
    let rec = w.take_episodes();
    assert_eq!(rec.len(), 1);
    let r = rec[0];
    assert!(r.lifelong && !r.solved);
    assert_eq!((r.steps, r.goals_reached, r.collisions), (9, 3, 0));
    let s = summarize(&rec);
    assert_eq!(s.throughput, Some(3.0 / 9.0));
    assert_eq!(s.goals_per_agent, Some(3.0));
    assert_eq!((s.sr, s.el), (0.0, None));
}

#[test]
fn a_goal_repeated_in_the_sequence_is_reached_at_the_next_timestep() {
    // POGEMA checks arrivals once per timestep: a next goal on the cell just reached
    // counts after the following step, not twice in one.
    let grid = Arc::new(Grid::from_ascii("...\n").unwrap());
    let inst = Instance {
        grid,
        starts: vec![0],
        goals: vec![1],
    };
    let src = InstanceSource::Sequenced {
        list: Arc::new(vec![inst]),
        sequences: Arc::new(vec![Arc::new(GoalSequences::from_lists(&[vec![1, 1, 2]]))]),
    };
    let mut w = World::new(lifelong(3), vec![src], 1).unwrap();
    w.reset(0, Some(1)).unwrap();
    step(&mut w, 4);
    assert_eq!(w.envs[0].tasks.reached, vec![1]);
    step(&mut w, 0);
    assert_eq!(w.envs[0].tasks.reached, vec![2]);
    assert_eq!(w.envs[0].state.goals[0], 2);
}

/// Every goal each agent was handed, in order, over `steps` timesteps of `policy`.
fn goal_trace(envs: usize, threads: usize, policy: BuiltinPolicy) -> Vec<Vec<Cell>> {
    let src = parse_source("random:20x20:0.2", 24).unwrap();
    let mut w = World::new(lifelong(60), vec![src; envs], threads).unwrap();
    w.reset(5, Some(6)).unwrap();
    let mut dones = vec![0u8; envs];
    let mut trace = vec![vec![]; 6 * 24];
    for _ in 0..(60 * 6 / envs + 60) {
        w.step_builtin_many(policy, WinnerRule::MaxId, true, 1, None, &mut dones)
            .unwrap();
        for e in &w.envs {
            if !e.active {
                continue;
            }
            for (i, &g) in e.state.goals.iter().enumerate() {
                let t = &mut trace[e.episode as usize * 24 + i];
                if t.last() != Some(&g) {
                    t.push(g);
                }
            }
        }
    }
    trace
}

#[test]
fn generated_goals_and_results_are_independent_of_threads_and_envs() {
    for policy in [BuiltinPolicy::Greedy, BuiltinPolicy::Expert] {
        let base = goal_trace(2, 1, policy);
        assert!(
            base.iter().filter(|t| t.len() > 2).count() > 24,
            "few arrivals"
        );
        assert_eq!(base, goal_trace(2, 2, policy), "{policy:?}: threads");
        let mut runs = vec![];
        for (envs, threads) in [(1, 1), (3, 2), (6, 2)] {
            let src = parse_source("random:20x20:0.2", 24).unwrap();
            let mut w = World::new(lifelong(60), vec![src; envs], threads).unwrap();
            let opt = RolloutOptions {
                seed: 5,
                episodes: 6,
                policy,
                winner: WinnerRule::MaxId,
                sample: true,
                observe: true,
            };
            let r = run(&mut w, &opt).unwrap();
            assert_eq!(r.summary.collisions, 0);
            assert!(r.summary.throughput.unwrap() > 0.0);
            runs.push(r.records);
        }
        let strip = |rs: &[dpcn_core::metrics::EpisodeRecord]| {
            rs.iter()
                .map(|r| (r.episode, r.goals_reached, r.moves, r.steps))
                .collect::<Vec<_>>()
        };
        assert_eq!(strip(&runs[0]), strip(&runs[1]), "{policy:?}: envs");
        assert_eq!(strip(&runs[0]), strip(&runs[2]), "{policy:?}: envs");
    }
}

#[test]
fn goals_seen_before_reuse_their_distance_field() {
    // a 3-cell map has 3 possible goals: the table never holds more fields than that,
    // however many goals are handed out over episodes on the same map
    let grid = Arc::new(Grid::from_ascii("...\n").unwrap());
    let inst = Instance {
        grid: grid.clone(),
        starts: vec![0],
        goals: vec![2],
    };
    let src = InstanceSource::List(Arc::new(vec![inst]));
    let mut w = World::new(lifelong(50), vec![src], 1).unwrap();
    w.reset(1, None).unwrap();
    let mut dones = [0u8];
    w.step_builtin_many(
        BuiltinPolicy::Expert,
        WinnerRule::MaxId,
        true,
        200,
        None,
        &mut dones,
    )
    .unwrap();
    let reached: u64 = w.take_episodes().iter().map(|r| r.goals_reached).sum();
    assert!(reached > 5, "{reached}");
    let e = &w.envs[0];
    assert!(e.state.dist.num_fields() <= 3);
    for c in 0..3 {
        let mut t = dpcn_core::dist::DistTable::default();
        t.rebuild(&grid, &[c]);
        let st = &e.state;
        if st.goals[0] == c {
            assert_eq!(st.dist.field(0), t.field(0));
        }
    }
}

#[test]
fn lacam_is_refused_in_lifelong_mode_naming_the_flags() {
    let src = parse_source("random:12x12:0.1", 4).unwrap();
    let mut w = World::new(lifelong(10), vec![src], 1).unwrap();
    w.reset(0, None).unwrap();
    let e = w
        .step_builtin_many(
            BuiltinPolicy::Lacam,
            WinnerRule::MaxId,
            true,
            1,
            None,
            &mut [0],
        )
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("--policy lacam") && e.contains("--lifelong"),
        "{e}"
    );
    let mut probs = vec![0.0; 4 * NUM_ACTIONS];
    let e = w
        .teacher_probs(dpcn_core::teacher::TeacherKind::Lacam, &mut probs)
        .unwrap_err()
        .to_string();
    assert!(e.contains("--policy lacam"), "{e}");
    let mut spec = dpcn_core::planner::PlannerSpec::default();
    spec.set("shield", "lacam").unwrap();
    let e = spec.check_episode(true).unwrap_err().to_string();
    assert!(
        e.contains("--shield lacam") && e.contains("--lifelong"),
        "{e}"
    );
    spec.check_episode(false).unwrap();
}

/// A lifelong run's positions replayed by `replay_goals` give back the goals the world
/// handed out, drawn (a random map) and from explicit sequences (the corridor), episode
/// by episode: what `dpcn validate --lifelong` checks a plan against.
#[test]
fn replaying_a_runs_positions_gives_its_goals() {
    use dpcn_core::lifelong::replay_goals;
    let drawn = parse_source("random:16x16:0.2", 12).unwrap();
    let (_, sequenced) = corridor();
    for (src, episode) in [(drawn.clone(), 0u64), (drawn, 3), (sequenced, 0)] {
        let inst = src.instance(7, episode).unwrap();
        let mut w = World::new(lifelong(80), vec![src.clone()], 1).unwrap();
        w.reset_from(7, episode, Some(episode + 1)).unwrap();
        let mut paths = w.envs[0].state.pos.clone();
        let mut handed: Vec<Vec<Cell>> = inst.goals.iter().map(|&g| vec![g]).collect();
        let mut dones = [0u8];
        for _ in 0..80 {
            w.step_builtin_many(
                BuiltinPolicy::Expert,
                WinnerRule::MaxId,
                true,
                1,
                None,
                &mut dones,
            )
            .unwrap();
            let e = &w.envs[0];
            if dones[0] == 1 {
                break;
            }
            paths.extend_from_slice(&e.state.pos);
            for (i, &g) in e.state.goals.iter().enumerate() {
                if handed[i].last() != Some(&g) {
                    handed[i].push(g);
                }
            }
        }
        let seqs = src.sequences(episode);
        let replayed = replay_goals(&inst.grid, &inst.goals, seqs, (7, episode), &paths);
        let total: usize = replayed.iter().map(Vec::len).sum();
        assert!(total > 3, "{total}");
        for (i, r) in replayed.iter().enumerate() {
            // every goal reached was the one handed out, in order (a repeated goal of an
            // explicit sequence shows once in `handed`)
            let mut cells: Vec<Cell> = r.iter().map(|&(_, c)| c).collect();
            cells.dedup();
            assert_eq!(
                cells[..],
                handed[i][..cells.len()],
                "agent {i} episode {episode}"
            );
        }
    }
}
