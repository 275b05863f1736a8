//! Behaviour pinned across refactors: fixed-seed runs through every public stepping path
//! (fused, round by round, in-Rust rollouts; greedy and expert; train and test mode;
//! every fixed winner rule; the 3x3 and the general observation path; blocking rewards)
//! are reduced to one digest each, and the digests must equal the ones in
//! `assets/golden.txt`. Those were written by the code as it stood before the
//! world/mapgen split, with `DPCN_GOLDEN_WRITE=1 cargo test --test golden`;
//! rewrite them only for a change that is meant to change numbers, and say so.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use dpcn_core::grid::NUM_ACTIONS;
use dpcn_core::instance::parse_source;
use dpcn_core::metrics::EpisodeRecord;
use dpcn_core::negotiate::{Mode, WinnerRule};
use dpcn_core::obs::VEC_LEN;
use dpcn_core::rollout::{run, RolloutOptions};
use dpcn_core::world::{BuiltinPolicy, World, WorldConfig};

/// FNV-1a over 64-bit words: order-sensitive and exact (floats go in by their bits).
struct Digest(u64);

impl Digest {
    fn new() -> Self {
        Digest(0xcbf2_9ce4_8422_2325)
    }
    fn word(&mut self, x: u64) {
        for b in x.to_le_bytes() {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn f32s(&mut self, xs: &[f32]) {
        for &x in xs {
            self.word(x.to_bits() as u64);
        }
    }
    fn bytes(&mut self, xs: &[u8]) {
        for &x in xs {
            self.word(x as u64);
        }
    }
    fn records(&mut self, rs: &[EpisodeRecord]) {
        for r in rs {
            for x in [
                r.env as u64,
                r.episode,
                r.agents as u64,
                r.solved as u64,
                r.steps as u64,
                r.moves,
                r.collisions,
                r.conflict_sets,
                r.decisions,
                r.rounds,
                r.resamples,
                r.fallbacks,
                r.reward.to_bits(),
            ] {
                self.word(x);
            }
        }
    }
}

fn world(spec: &str, agents: usize, envs: usize, cfg: WorldConfig) -> World {
    World::new(cfg, vec![parse_source(spec, agents).unwrap(); envs], 1).unwrap()
}

/// Expert or greedy p_i, then `step_fused`, for `steps` timesteps.
fn fused(mut w: World, expert: bool, rule: WinnerRule, sample: bool, steps: usize) -> u64 {
    let n = w.num_agents();
    let per = w.obs_len();
    w.reset(11, Some(3 * w.num_envs() as u64)).unwrap();
    let (mut obs, mut vec) = (vec![0.0; n * per], vec![0.0; n * VEC_LEN]);
    let (mut probs, mut rew) = (vec![0.0; n * NUM_ACTIONS], vec![0.0; n]);
    let mut dones = vec![0; w.num_envs()];
    w.observe(&mut obs, &mut vec).unwrap();
    let mut d = Digest::new();
    d.f32s(&obs);
    d.f32s(&vec);
    for _ in 0..steps {
        if expert {
            w.expert_probs(&mut probs).unwrap();
        } else {
            w.greedy_probs(&mut probs).unwrap();
        }
        d.f32s(&probs);
        w.step_fused(
            &probs,
            sample,
            rule,
            Some(&mut rew),
            &mut dones,
            &mut obs,
            &mut vec,
            true,
        )
        .unwrap();
        d.f32s(&obs);
        d.f32s(&vec);
        d.f32s(&rew);
        d.bytes(&dones);
    }
    d.records(&w.take_episodes());
    d.0
}

/// The Python-style path: intend, then conflict sets and builtin winners round by
/// round, then step.
fn rounds(mut w: World, rule: WinnerRule, steps: usize) -> u64 {
    let n = w.num_agents();
    let per = w.obs_len();
    w.reset(5, None).unwrap();
    let (mut obs, mut vec) = (vec![0.0; n * per], vec![0.0; n * VEC_LEN]);
    let (mut probs, mut rew) = (vec![0.0; n * NUM_ACTIONS], vec![0.0; n]);
    let mut dones = vec![0; w.num_envs()];
    let (mut se, mut sm, mut sk, mut sc) = (vec![0; n], vec![0; n * 5], vec![0; n], vec![0; n]);
    let mut inten = vec![0; n];
    let mut d = Digest::new();
    for _ in 0..steps {
        w.observe(&mut obs, &mut vec).unwrap();
        d.f32s(&obs);
        d.f32s(&vec);
        w.greedy_probs(&mut probs).unwrap();
        w.intend(&probs, true).unwrap();
        loop {
            let k = w.conflict_sets(&mut se, &mut sm, &mut sk, &mut sc).unwrap();
            if k == 0 {
                break;
            }
            for x in [&se, &sm, &sk, &sc] {
                for &v in x.iter().take(k * 5) {
                    d.word(v as u64);
                }
            }
            let mut win = vec![0; k];
            w.builtin_winners(rule, &mut win).unwrap();
            w.intentions(&mut inten).unwrap();
            for &v in win.iter().chain(&inten) {
                d.word(v as u64);
            }
            w.resolve(&win).unwrap();
        }
        w.step(Some(&mut rew), &mut dones, true).unwrap();
        d.f32s(&rew);
        d.bytes(&dones);
    }
    d.records(&w.take_episodes());
    d.0
}

fn rollout(mut w: World, policy: BuiltinPolicy, rule: WinnerRule, observe: bool) -> u64 {
    let opt = RolloutOptions {
        seed: 3,
        episodes: 10,
        policy,
        winner: rule,
        sample: true,
        observe,
    };
    let res = run(&mut w, &opt).unwrap();
    let mut d = Digest::new();
    d.records(&res.records);
    for e in &w.envs {
        let (o, v) = e.own_observation();
        d.f32s(o);
        d.f32s(v);
    }
    d.0
}

fn cfg(mode: Mode, fov: usize, blocking: bool, max_steps: u32) -> WorldConfig {
    WorldConfig {
        fov,
        max_steps,
        mode,
        blocking,
        ..Default::default()
    }
}

fn digests() -> BTreeMap<&'static str, u64> {
    use BuiltinPolicy::{Expert, Greedy};
    use Mode::{Test, Train};
    use WinnerRule::{Hr, MaxId, Random};
    let mut m = BTreeMap::new();
    let r = "random:20x20:0.3";
    m.insert(
        "fused_greedy_maxid_test_fov3",
        fused(
            world(r, 12, 3, cfg(Test, 3, false, 60)),
            false,
            MaxId,
            true,
            150,
        ),
    );
    m.insert(
        "fused_greedy_hr_train_fov5_blocking",
        fused(
            world(r, 12, 3, cfg(Train, 5, true, 60)),
            false,
            Hr,
            true,
            150,
        ),
    );
    m.insert(
        "fused_expert_random_test_argmax",
        fused(
            world(r, 16, 2, cfg(Test, 3, false, 80)),
            true,
            Random,
            false,
            120,
        ),
    );
    m.insert(
        "fused_greedy_random_train_training_maps",
        fused(
            world("training", 10, 2, cfg(Train, 3, true, 50)),
            false,
            Random,
            true,
            100,
        ),
    );
    m.insert(
        "rounds_greedy_hr_test",
        rounds(world(r, 20, 3, cfg(Test, 3, false, 50)), Hr, 80),
    );
    m.insert(
        "rounds_greedy_random_train_fov7",
        rounds(world(r, 20, 2, cfg(Train, 7, true, 50)), Random, 60),
    );
    m.insert(
        "rollout_greedy_maxid",
        rollout(
            world(r, 16, 4, cfg(Test, 3, false, 100)),
            Greedy,
            MaxId,
            true,
        ),
    );
    m.insert(
        "rollout_expert_hr_train",
        rollout(
            world(
                "random-independent:24x24:0.2",
                16,
                3,
                cfg(Train, 5, false, 100),
            ),
            Expert,
            Hr,
            true,
        ),
    );
    m
}

#[test]
fn same_seed_same_numbers_as_before_the_refactor() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/assets/golden.txt");
    let got = digests();
    let mut text = String::new();
    for (k, v) in &got {
        writeln!(text, "{k} {v:016x}").unwrap();
    }
    if std::env::var_os("DPCN_GOLDEN_WRITE").is_some() {
        std::fs::write(path, &text).unwrap();
        return;
    }
    let want = std::fs::read_to_string(path).unwrap();
    assert_eq!(
        text, want,
        "fixed-seed digests changed (left: now, right: {path})"
    );
}
