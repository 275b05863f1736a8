//! PNSE, the pointer network over the members of one conflict set (appendix B), as
//! `python/dpcn/nets/pnse.py` computes it: each member encoded from [c_i, its intention
//! (one-hot), the intention's offset, its normalized BFS distance to goal, whether it
//! stays, the set kind]; a glimpse (mean of the member embeddings); additive attention
//! v^T tanh(W1 e_j + W2 g) scores each member; the winner is the argmax (or a draw from
//! the softmax) over the real members.

use super::{relu, tanh, Linear, Weights};
use crate::error::{Error, Result};
use crate::grid::{ACTION_DELTA, NUM_ACTIONS};
use crate::negotiate::{SetKind, MAX_SET};

/// intention one-hot (5), offset (2), distance (1), stays (1), set kind one-hot (2)
pub const MEMBER_FEATURES: usize = NUM_ACTIONS + 2 + 1 + 1 + 2;

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PnseConfig {
    pub hidden_dim: usize,
    pub width: usize,
}

#[derive(Debug, Clone)]
pub struct Pnse {
    pub cfg: PnseConfig,
    enc0: Linear,
    enc2: Linear,
    w_member: Linear,
    w_glimpse: Linear,
    v: Vec<f32>,
}

/// One member as PNSE sees it.
#[derive(Debug, Clone, Copy)]
pub struct Member<'a> {
    /// c_i, the intention network's hidden state [hidden_dim]
    pub hidden: &'a [f32],
    pub intention: u8,
    /// v_i's normalized shortest-path distance to the goal
    pub dist: f32,
}

impl Pnse {
    pub fn read(path: &str) -> Result<Pnse> {
        Pnse::from_weights(&Weights::read(path)?)
    }

    pub fn from_weights(w: &Weights) -> Result<Pnse> {
        w.expect_kind("pnse")?;
        let cfg = PnseConfig {
            hidden_dim: w.config_usize("hidden_dim")?,
            width: w.config_usize("width")?,
        };
        let wd = cfg.width;
        Ok(Pnse {
            enc0: w.linear("encode.0", cfg.hidden_dim + MEMBER_FEATURES, wd, true)?,
            enc2: w.linear("encode.2", wd, wd, true)?,
            w_member: w.linear("w_member", wd, wd, false)?,
            w_glimpse: w.linear("w_glimpse", wd, wd, true)?,
            v: w.tensor("v.weight", &[1, wd])?,
            cfg,
        })
    }

    /// Checks that this PNSE reads hidden states of the intention network's size.
    pub fn check_hidden(&self, lstm: usize, file: &str) -> Result<()> {
        if self.cfg.hidden_dim == lstm {
            Ok(())
        } else {
            Err(Error::config(
                "weights",
                file,
                format!(
                    "PNSE reads hidden states of size {}, the intention network's are {lstm}",
                    self.cfg.hidden_dim
                ),
            ))
        }
    }

    /// The score of every member (the logits of the winner distribution), into
    /// `scores[..members.len()]`.
    pub fn scores(&self, members: &[Member], kind: SetKind, scores: &mut [f32]) {
        let n = members.len();
        debug_assert!(n <= MAX_SET);
        let inp = self.cfg.hidden_dim + MEMBER_FEATURES;
        let mut x = vec![0.0; inp * n];
        fill_inputs(&mut x, members, kind, self.cfg.hidden_dim);
        self.scores_from(&x, n, self.cfg.width, scores);
    }

    fn scores_from(&self, x: &[f32], n: usize, wd: usize, scores: &mut [f32]) {
        let mut e1 = vec![0.0; n * wd];
        self.enc0.forward(x, n, &mut e1);
        relu(&mut e1);
        let mut e = vec![0.0; n * wd];
        self.enc2.forward(&e1, n, &mut e);
        relu(&mut e);
        let mut glimpse = vec![0.0; wd];
        for row in e.chunks_exact(wd) {
            for (g, v) in glimpse.iter_mut().zip(row) {
                *g += v;
            }
        }
        for g in glimpse.iter_mut() {
            *g /= n as f32;
        }
        let mut wg = vec![0.0; wd];
        self.w_glimpse.forward(&glimpse, 1, &mut wg);
        let mut wm = vec![0.0; n * wd];
        self.w_member.forward(&e, n, &mut wm);
        for j in 0..n {
            let mut s = 0.0;
            for k in 0..wd {
                s += self.v[k] * tanh(wm[j * wd + k] + wg[k]);
            }
            scores[j] = s;
        }
    }

    /// The member index with the highest score (ties: the first, as torch's argmax).
    pub fn winner(&self, members: &[Member], kind: SetKind) -> usize {
        let mut s = [0.0f32; MAX_SET];
        self.scores(members, kind, &mut s);
        let mut best = 0;
        for j in 1..members.len() {
            if s[j] > s[best] {
                best = j;
            }
        }
        best
    }
}

fn fill_inputs(x: &mut [f32], members: &[Member], kind: SetKind, hd: usize) {
    let inp = hd + MEMBER_FEATURES;
    for (j, m) in members.iter().enumerate() {
        let row = &mut x[j * inp..(j + 1) * inp];
        row[..hd].copy_from_slice(&m.hidden[..hd]);
        let f = &mut row[hd..];
        f.fill(0.0);
        let a = m.intention as usize;
        f[a] = 1.0;
        f[NUM_ACTIONS] = ACTION_DELTA[a].0 as f32;
        f[NUM_ACTIONS + 1] = ACTION_DELTA[a].1 as f32;
        f[NUM_ACTIONS + 2] = m.dist;
        f[NUM_ACTIONS + 3] = if a == 0 { 1.0 } else { 0.0 };
        f[NUM_ACTIONS + 4 + kind as usize] = 1.0;
    }
}
