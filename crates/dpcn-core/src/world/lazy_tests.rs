//! Lazy distance fields (`dist::DistTable` past its memory budget) give every planner
//! the distances and bits the dense fields hold, so a plan forced into lazy mode by a
//! tiny budget is the dense mode's plan, step by step, observations included.

use super::*;
use crate::instance::parse_source;
use crate::limits::lazy_dist_min_bytes;

/// Positions and observations of every timestep, the records, and whether every
/// episode's fields were lazy.
type Trace = (Vec<Vec<Cell>>, Vec<Vec<f32>>, Vec<EpisodeRecord>, bool);

/// Every position and observation of episodes 0..episodes of `spec` under `policy`.
fn trace(
    spec: &str,
    agents: usize,
    policy: BuiltinPolicy,
    lifelong: bool,
    dist_memory: usize,
    episodes: u64,
) -> Trace {
    let src = parse_source(spec, agents).unwrap();
    let cfg = WorldConfig {
        max_steps: 160,
        lifelong,
        dist_memory,
        ..Default::default()
    };
    let mut w = World::new(cfg.clone(), vec![src], 1).unwrap();
    let (mut pos, mut obs, mut records, mut lazy) = (vec![], vec![], vec![], true);
    for g in 0..episodes {
        let env = &mut w.envs[0];
        env.load(&cfg, 11, g).unwrap();
        lazy &= env.state.dist.is_lazy();
        loop {
            let done = env
                .step_builtin(&cfg, policy, WinnerRule::MaxId, true, true)
                .unwrap();
            pos.push(env.state.pos.clone());
            obs.push(env.own_obs.clone());
            obs.push(env.own_vec.clone());
            if done {
                break;
            }
        }
        records.append(&mut env.finished);
    }
    (pos, obs, records, lazy)
}

#[test]
fn plans_in_lazy_mode_equal_the_dense_plans() {
    let cases = [
        ("random:32x32:0.2", 60, BuiltinPolicy::Lacam, false),
        ("random:32x32:0.2", 60, BuiltinPolicy::Expert, false),
        ("random:24x40:0.3", 40, BuiltinPolicy::Greedy, false),
        ("random:32x32:0.15", 40, BuiltinPolicy::Expert, true),
    ];
    for (spec, agents, policy, lifelong) in cases {
        let (dense, obs_d, rec_d, lazy_d) = trace(spec, agents, policy, lifelong, DEFAULT_DM, 3);
        // the least budget lazy fields accept: dense fields are far above it
        let tiny = lazy_dist_min_bytes(agents, 40 * 40);
        let (lazy, obs_l, rec_l, lazy_l) = trace(spec, agents, policy, lifelong, tiny, 3);
        let what = format!("{spec} {agents} {policy:?} lifelong={lifelong}");
        assert!(!lazy_d && lazy_l, "{what}: modes");
        assert!(!rec_d.is_empty(), "{what}");
        if policy == BuiltinPolicy::Lacam {
            assert!(rec_d.iter().all(|r| r.solved), "{what}: {rec_d:?}");
        }
        assert_eq!(rec_d, rec_l, "{what}: records");
        assert!(dense == lazy, "{what}: positions differ");
        assert!(obs_d == obs_l, "{what}: observations differ");
    }
}

const DEFAULT_DM: usize = crate::limits::DEFAULT_DIST_MEMORY;

#[test]
fn a_budget_below_what_lazy_fields_need_is_a_config_error_naming_the_flag() {
    let src = parse_source("random:32x32:0.2", 20).unwrap();
    let cfg = WorldConfig {
        dist_memory: 1000,
        ..Default::default()
    };
    let mut w = World::new(cfg, vec![src], 1).unwrap();
    let e = w.reset(0, Some(1)).unwrap_err().to_string();
    assert!(
        e.contains("--dist-memory") && e.contains("dist_memory"),
        "{e}"
    );
}
