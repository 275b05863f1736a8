//! The intention network's forward pass split into blocks of agents' rows across a
//! pool's threads: bit-identical to one block on one thread, in the network alone and
//! in the native planner's whole timestep.

use std::sync::Arc;

use super::intention::Io;
use super::{IntentionNet, IntentionScratch, NativePlanner};
use crate::grid::NUM_ACTIONS;
use crate::instance::{random_agents, Instance, InstanceSource};
use crate::mapgen::{random_grid, Placement};
use crate::planner::PlannerSpec;
use crate::rng::Rng;
use crate::rollout::run_native;
use crate::world::{World, WorldConfig};

fn shipped_net() -> IntentionNet {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../python/dpcn/checkpoints/intention_small.safetensors"
    );
    IntentionNet::read(path).unwrap()
}

/// Outputs (h, c, msg, logits, hidden) of two timesteps of `n` agents on random inputs,
/// in blocks of `block` rows, run inside a pool of `threads` threads.
fn outputs(net: &IntentionNet, n: usize, block: usize, threads: usize) -> Vec<Vec<f32>> {
    let cfg = &net.cfg;
    let mut rng = Rng::from_keys(&[7, n as u64]);
    let mut rand = |len: usize| -> Vec<f32> { (0..len).map(|_| rng.next_f32() - 0.5).collect() };
    let (obs, vec) = (rand(n * net.obs_len()), rand(n * cfg.vec_len));
    let (mut h, mut c, mut msg) = (
        rand(n * cfg.lstm),
        rand(n * cfg.lstm),
        rand(n * cfg.msg_dim),
    );
    let mut logits = vec![0.0; n * NUM_ACTIONS];
    let mut hidden = vec![0.0; n * cfg.lstm];
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let mut scratch = IntentionScratch::default();
    pool.install(|| {
        for _ in 0..2 {
            let io = Io {
                obs: &obs,
                vec: &vec,
                h: &mut h,
                c: &mut c,
                msg: &mut msg,
                logits: &mut logits,
                hidden: &mut hidden,
                value: None,
            };
            net.forward_blocks(&mut scratch, n, block, io);
        }
    });
    vec![h, c, msg, logits, hidden]
}

#[test]
fn blocks_across_threads_equal_one_block_bit_for_bit() {
    let net = shipped_net();
    for n in [1, 37, 300] {
        let one = outputs(&net, n, n, 1);
        assert!(
            one[3].iter().any(|&x| x != 0.0),
            "the logits were never written"
        );
        for (block, threads) in [(16, 2), (64, 2), (100, 1)] {
            let split = outputs(&net, n, block, threads);
            for (a, b) in one.iter().zip(&split) {
                let same = a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
                assert!(same, "n {n}, blocks of {block} on {threads} threads differ");
            }
        }
    }
}

/// One env with more agents than a block (`ROW_BLOCK`): the native planner's episodes
/// at one and two threads are the same.
#[test]
fn native_planner_one_env_many_agents_same_at_one_and_two_threads() {
    let mut rng = Rng::from_keys(&[11]);
    let g = Arc::new(random_grid(40, 40, 0.1, Placement::Exact, &mut rng).unwrap());
    let agents = super::intention::ROW_BLOCK + 44;
    let insts: Vec<Instance> = (0..2)
        .map(|_| {
            let (starts, goals) = random_agents(&g, agents, &mut rng).unwrap();
            Instance {
                grid: g.clone(),
                starts,
                goals,
            }
        })
        .collect();
    let play = |threads: usize| {
        let cfg = WorldConfig {
            max_steps: 12,
            ..Default::default()
        };
        let src = InstanceSource::List(Arc::new(insts.clone()));
        let mut w = World::new(cfg, vec![src], threads).unwrap();
        let spec = PlannerSpec {
            winner: crate::negotiate::WinnerRule::MaxId,
            ..PlannerSpec::default()
        };
        let mut p = NativePlanner::new(shipped_net(), None, spec).unwrap();
        run_native(&mut w, &mut p, 3, 2).unwrap().records
    };
    let one = play(1);
    assert_eq!(one.len(), 2);
    assert_eq!(one, play(2));
}
