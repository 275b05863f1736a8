//! The shields inside the native planner (PIBT, PNSE ties, LaCAM), with the shipped
//! intention network.

use std::sync::Arc;

use crate::grid::Grid;
use crate::instance::{random_agents, Instance, InstanceSource};
use crate::mapgen::{random_grid, Placement};
use crate::metrics::EpisodeRecord;
use crate::negotiate::WinnerRule;
use crate::nets::{IntentionNet, NativePlanner, Pnse};
use crate::planner::PlannerSpec;
use crate::rng::Rng;
use crate::rollout::run_native;
use crate::shield::{Shield, ShieldTies};
use crate::world::{World, WorldConfig};

fn shipped_net() -> IntentionNet {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../python/dpcn/checkpoints/intention_small.safetensors"
    );
    IntentionNet::read(path).unwrap()
}

fn shipped_pnse() -> Pnse {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../python/dpcn/checkpoints/pnse.safetensors"
    );
    Pnse::read(path).unwrap()
}

fn play(insts: &[Instance], shield: Shield, threads: usize, envs: usize) -> Vec<EpisodeRecord> {
    play_with(insts, shield, None, threads, envs)
}

/// `play` with PNSE loaded and these tie-breaks (winners stay max-id's).
fn play_with(
    insts: &[Instance],
    shield: Shield,
    ties: Option<ShieldTies>,
    threads: usize,
    envs: usize,
) -> Vec<EpisodeRecord> {
    let cfg = WorldConfig {
        max_steps: 128,
        ..Default::default()
    };
    let src = InstanceSource::List(Arc::new(insts.to_vec()));
    let mut w = World::new(cfg, vec![src; envs], threads).unwrap();
    let pnse = ties.map(|_| shipped_pnse());
    let spec = PlannerSpec {
        winner: WinnerRule::MaxId,
        shield,
        shield_ties: ties.unwrap_or_default(),
        // A node budget only: a time budget could end a search at one thread count
        // and not at the other.
        lacam: crate::lacam::Budget {
            max_nodes: 50_000,
            max_seconds: 0.0,
        },
        ..PlannerSpec::default()
    };
    let mut p = NativePlanner::new(shipped_net(), pnse, spec).unwrap();
    let mut records = run_native(&mut w, &mut p, 5, insts.len() as u64)
        .unwrap()
        .records;
    records.sort_by_key(|r| r.episode);
    records
}

fn corridor_cases() -> Vec<Instance> {
    // A corridor with one side pocket: the agents stand on each other's goals (next
    // to each other, then at both ends), so one must wait in the pocket.
    let g = Arc::new(Grid::from_ascii("@@.@@\n.....\n").unwrap());
    let case = |a: (usize, usize), b: (usize, usize)| Instance {
        grid: g.clone(),
        starts: vec![g.cell(a.0, a.1), g.cell(b.0, b.1)],
        goals: vec![g.cell(b.0, b.1), g.cell(a.0, a.1)],
    };
    vec![case((1, 1), (1, 2)), case((1, 0), (1, 4))]
}

#[test]
fn native_shields_solve_the_corridor_swaps() {
    let cases = corridor_cases();
    let dpcn = play(&cases, Shield::None, 1, 1);
    // Reported, not asserted: what the paper's planner does here.
    eprintln!(
        "pure DPCN: solved {:?}, steps {:?}",
        dpcn.iter().map(|r| r.solved).collect::<Vec<_>>(),
        dpcn.iter().map(|r| r.steps).collect::<Vec<_>>()
    );
    for shield in [Shield::Pibt, Shield::PibtSample, Shield::Lacam] {
        for r in play(&cases, shield, 1, 1) {
            assert_eq!((r.collisions, r.conflict_sets), (0, 0));
            assert!(r.solved, "{} on case {}: {r:?}", shield.name(), r.episode);
        }
    }
}

/// Two agents swapping the ends of a corridor, and three on a 2x2 block where two
/// must trade places: no solution exists.
fn unsolvable_cases() -> Vec<Instance> {
    let g = Arc::new(Grid::from_ascii(&".".repeat(300)).unwrap());
    let corridor = Instance {
        grid: g.clone(),
        starts: vec![g.cell(0, 0), g.cell(0, 299)],
        goals: vec![g.cell(0, 299), g.cell(0, 0)],
    };
    let g = Arc::new(Grid::from_ascii("..\n..\n").unwrap());
    let block = Instance {
        grid: g.clone(),
        starts: vec![g.cell(0, 0), g.cell(0, 1), g.cell(1, 1)],
        goals: vec![g.cell(0, 1), g.cell(0, 0), g.cell(1, 1)],
    };
    vec![corridor, block]
}

#[test]
fn the_lacam_shield_ends_an_unsolvable_instance_within_its_budget() {
    // No step limit of its own: the budget (one for the episode, the reference's
    // and the network-ranked searches together) ends the episode, at once.
    for (k, inst) in unsolvable_cases().into_iter().enumerate() {
        let cfg = WorldConfig {
            max_steps: u32::MAX,
            ..Default::default()
        };
        let src = InstanceSource::List(Arc::new(vec![inst]));
        let mut w = World::new(cfg, vec![src], 1).unwrap();
        let spec = PlannerSpec {
            winner: WinnerRule::MaxId,
            shield: Shield::Lacam,
            lacam: crate::lacam::Budget {
                max_nodes: 20_000,
                max_seconds: 0.0,
            },
            ..PlannerSpec::default()
        };
        let mut p = NativePlanner::new(shipped_net(), None, spec).unwrap();
        let res = run_native(&mut w, &mut p, 5, 1).unwrap();
        let r = res.records[0];
        assert!(!r.solved, "case {k}: {r:?}");
        assert_eq!(
            r.steps, 1,
            "case {k}: ended after its first timestep: {r:?}"
        );
        let log = p.take_shield_log();
        assert_eq!(log.len(), 1, "case {k}: one solve: {log:?}");
        // The reference's and the network-ranked searches stopped at the node
        // budget, all of them together.
        assert!(
            log[0].plan.outcome.nodes <= 20_000,
            "case {k}: {:?}",
            log[0]
        );
        assert!(!log[0].reference_solved && !log[0].net_solved);
    }
}

/// LaCAM alone (`--policy lacam`) on `insts` with the node budget of `play`.
fn lacam_alone(insts: &[Instance], envs: usize) -> Vec<EpisodeRecord> {
    let cfg = WorldConfig {
        max_steps: 128,
        ..Default::default()
    };
    let src = InstanceSource::List(Arc::new(insts.to_vec()));
    let mut w = World::new(cfg, vec![src; envs], 1).unwrap();
    let budget = crate::lacam::Budget {
        max_nodes: 50_000,
        max_seconds: 0.0,
    };
    w.set_teacher_budget_scope(budget, true);
    let opt = crate::rollout::RolloutOptions {
        seed: 5,
        episodes: insts.len() as u64,
        policy: crate::world::BuiltinPolicy::Lacam,
        winner: WinnerRule::MaxId,
        sample: true,
        observe: false,
    };
    let mut records = crate::rollout::run(&mut w, &opt).unwrap().records;
    records.sort_by_key(|r| r.episode);
    records
}

#[test]
fn the_lacam_shield_is_never_worse_than_lacam_alone() {
    // The same instances, seed and node budget for LaCAM alone and the shield, per
    // episode: the shield solves what LaCAM solves, in no more timesteps (EL) and no
    // more moves (TM).
    for insts in [fuzzed(12), corridor_cases()] {
        let lacam = lacam_alone(&insts, 3);
        let shield = play(&insts, Shield::Lacam, 1, 3);
        assert_eq!(lacam.len(), shield.len());
        for (l, s) in lacam.iter().zip(&shield) {
            assert_eq!(l.episode, s.episode);
            assert!(s.solved || !l.solved, "{s:?} vs LaCAM {l:?}");
            if l.solved {
                let better = s.steps <= l.steps && s.moves <= l.moves;
                assert!(better, "{s:?} vs LaCAM {l:?}");
            }
        }
    }
}

fn fuzzed(count: u64) -> Vec<Instance> {
    let mut rng = Rng::from_keys(&[77]);
    (0..count)
        .map(|k| {
            // One agent count per world: 24 agents on 10x10 to 16x16 maps at 10-30%
            // obstacles (dense on the small ones).
            let side = 10 + (k % 4) as usize * 2;
            let density = [0.1, 0.2, 0.3][k as usize % 3];
            let g = random_grid(side, side, density, Placement::Exact, &mut rng).unwrap();
            let (starts, goals) = random_agents(&g, 24, &mut rng).unwrap();
            Instance {
                grid: Arc::new(g),
                starts,
                goals,
            }
        })
        .collect()
}

#[test]
fn shields_never_collide_and_do_not_depend_on_threads() {
    let insts = fuzzed(12);
    for shield in [Shield::Pibt, Shield::PibtSample, Shield::Lacam] {
        let one = collision_free_at_1_and_2_threads(&insts, shield, None);
        if shield == Shield::Lacam {
            let solved = one.iter().filter(|r| r.solved).count();
            assert_eq!(solved, insts.len(), "{one:?}");
        }
    }
}

/// One thread's records, after checking that they have no collision and equal two
/// threads'.
fn collision_free_at_1_and_2_threads(
    insts: &[Instance],
    shield: Shield,
    ties: Option<ShieldTies>,
) -> Vec<EpisodeRecord> {
    let one = play_with(insts, shield, ties, 1, 3);
    for r in &one {
        // Collisions are counted by the env's execution, not assumed; a shield's
        // joint move is collision-free, so no conflict set ever forms either.
        assert_eq!(
            (r.collisions, r.conflict_sets),
            (0, 0),
            "{}: {r:?}",
            shield.name()
        );
    }
    let two = play_with(insts, shield, ties, 2, 3);
    assert_eq!(key(&one), key(&two), "{}", shield.name());
    one
}

fn key(rs: &[EpisodeRecord]) -> Vec<(u64, bool, u32, u64)> {
    rs.iter()
        .map(|r| (r.episode, r.solved, r.steps, r.moves))
        .collect()
}

#[test]
fn pnse_ties_never_collide_and_do_not_depend_on_threads() {
    let insts = fuzzed(12);
    for shield in [Shield::Pibt, Shield::PibtSample] {
        let one = collision_free_at_1_and_2_threads(&insts, shield, Some(ShieldTies::Pnse));
        // PNSE loaded but the distance ties: the run without PNSE, exactly (PNSE
        // picks no winners under max-id and breaks no ties).
        let kept = play_with(&insts, shield, Some(ShieldTies::Distance), 1, 3);
        let plain = play(&insts, shield, 1, 3);
        assert_eq!(key(&kept), key(&plain), "{}", shield.name());
        // And the PNSE ties do change the runs somewhere (they are not a no-op).
        assert_ne!(key(&one), key(&plain), "{}", shield.name());
    }
}

#[test]
fn pnse_ties_without_pnse_or_with_another_shield_are_refused() {
    let insts = corridor_cases();
    let src = InstanceSource::List(Arc::new(insts.clone()));
    let mut w = World::new(WorldConfig::default(), vec![src; 1], 1).unwrap();
    w.reset(5, Some(insts.len() as u64)).unwrap();
    let mut dones = vec![0u8; 1];
    let spec = PlannerSpec {
        winner: WinnerRule::MaxId,
        shield: Shield::Pibt,
        shield_ties: ShieldTies::Pnse,
        ..PlannerSpec::default()
    };
    let err = NativePlanner::new(shipped_net(), None, spec.clone())
        .err()
        .unwrap();
    assert!(err.to_string().contains("needs PNSE weights"), "{err}");
    // A field changed after `new` is caught by `step`.
    let mut p = NativePlanner::new(shipped_net(), Some(shipped_pnse()), spec).unwrap();
    p.spec.shield = Shield::Lacam;
    let err = p.step(&mut w, &mut dones).unwrap_err().to_string();
    assert!(err.contains("--shield pibt or pibt-sample"), "{err}");
}

/// Lifelong MAPF with the native planner: pure DPCN (PNSE winners), the PIBT shields
/// and the LaCAM shield's refusal. Every run reaches goals, executes no collision and
/// gives the same records at 1 and 2 threads.
#[test]
fn the_native_planner_runs_lifelong_and_refuses_the_lacam_shield() {
    let cfg = WorldConfig {
        max_steps: 48,
        lifelong: true,
        ..Default::default()
    };
    let src = crate::instance::parse_source("random:16x16:0.2", 24).unwrap();
    let run = |spec: &PlannerSpec, threads: usize| {
        let mut w = World::new(cfg.clone(), vec![src.clone(); 2], threads).unwrap();
        let mut p = NativePlanner::new(shipped_net(), Some(shipped_pnse()), spec.clone()).unwrap();
        run_native(&mut w, &mut p, 3, 4).unwrap().records
    };
    let specs = [
        PlannerSpec::default(),
        PlannerSpec {
            winner: WinnerRule::MaxId,
            shield: Shield::Pibt,
            ..PlannerSpec::default()
        },
        PlannerSpec {
            winner: WinnerRule::MaxId,
            shield: Shield::PibtSample,
            ..PlannerSpec::default()
        },
    ];
    for spec in &specs {
        let one = run(spec, 1);
        assert_eq!(one.len(), 4);
        for r in &one {
            assert!(r.lifelong && !r.solved && r.steps == 48, "{r:?}");
            assert!(r.goals_reached > 0 && r.collisions == 0, "{r:?}");
        }
        assert_eq!(one, run(spec, 2), "{}", spec.name());
    }
    let spec = PlannerSpec {
        shield: Shield::Lacam,
        ..PlannerSpec::default()
    };
    let mut w = World::new(cfg.clone(), vec![src.clone()], 1).unwrap();
    w.reset(0, Some(1)).unwrap();
    let mut p = NativePlanner::new(shipped_net(), Some(shipped_pnse()), spec).unwrap();
    let err = p.step(&mut w, &mut [0]).unwrap_err().to_string();
    assert!(
        err.contains("--shield lacam") && err.contains("--lifelong"),
        "{err}"
    );
}

/// The LaCAM shield's searches on one instance (node budget only).
fn shield_log(inst: Instance) -> Vec<crate::nets::lacam_shield::ShieldSearch> {
    let src = InstanceSource::List(Arc::new(vec![inst]));
    let mut w = World::new(WorldConfig::default(), vec![src], 1).unwrap();
    let spec = PlannerSpec {
        winner: WinnerRule::MaxId,
        shield: Shield::Lacam,
        lacam: crate::lacam::Budget {
            max_nodes: 50_000,
            max_seconds: 0.0,
        },
        ..PlannerSpec::default()
    };
    let mut p = NativePlanner::new(shipped_net(), None, spec).unwrap();
    run_native(&mut w, &mut p, 5, 1).unwrap();
    p.take_shield_log()
}

#[test]
fn the_lacam_shield_runs_the_network_only_where_it_can_change_the_plan() {
    // Two agents crossing an open room on separate rows: LaCAM's plan walks both on
    // shortest paths without a wait (sum of costs at its lower bound), which no plan
    // beats, so the network-ranked searches are skipped.
    let g = Arc::new(Grid::new(8, 8).unwrap());
    let free = Instance {
        grid: g.clone(),
        starts: vec![g.cell(0, 0), g.cell(7, 7)],
        goals: vec![g.cell(0, 7), g.cell(7, 0)],
    };
    let log = shield_log(free);
    assert!(!log.is_empty());
    for s in &log {
        assert!(
            s.reference_solved && s.net_nodes == 0 && !s.net_chosen,
            "{s:?}"
        );
    }
    // Dense teams: the reference waits, and the network's searches run.
    let mut rng = Rng::from_keys(&[17]);
    let mut searched = 0;
    for _ in 0..4 {
        let g = Arc::new(random_grid(16, 16, 0.3, Placement::Exact, &mut rng).unwrap());
        let (starts, goals) = random_agents(&g, 50, &mut rng).unwrap();
        let log = shield_log(Instance {
            grid: g,
            starts,
            goals,
        });
        searched += log.iter().filter(|s| s.net_nodes > 0).count();
    }
    assert!(searched >= 2, "{searched}");
}
