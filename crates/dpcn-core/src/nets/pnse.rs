//! PNSE, the pointer network over the members of one conflict set (appendix B), as
//! `python/dpcn/nets/pnse.py` computes it: each member encoded from [c_i, its intention
//! (one-hot), the intention's offset, its normalized BFS distance to goal, whether it
//! stays, the set kind]; a glimpse (mean of the member embeddings); additive attention
//! v^T tanh(W1 e_j + W2 g) scores each member; the winner is the argmax (or a draw from
//! the softmax) over the real members.

use super::gemm::{gemm, Store};
use super::{tanh, Linear, Weights};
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
        self.scores_with(&mut PnseScratch::default(), members, kind, scores);
    }

    /// `scores` with caller-owned buffers (sized on first use, then reused).
    pub fn scores_with(
        &self,
        s: &mut PnseScratch,
        members: &[Member],
        kind: SetKind,
        scores: &mut [f32],
    ) {
        let n = members.len();
        assert!(n <= MAX_SET && scores.len() >= n);
        if n == 0 {
            return;
        }
        let (hd, wd) = (self.cfg.hidden_dim, self.cfg.width);
        let inp = hd + MEMBER_FEATURES;
        if s.x.len() != MAX_SET * inp || s.e.len() != MAX_SET * wd {
            *s = PnseScratch {
                x: vec![0.0; MAX_SET * inp],
                e1: vec![0.0; MAX_SET * wd],
                e: vec![0.0; MAX_SET * wd],
                wm: vec![0.0; MAX_SET * wd],
                glimpse: vec![0.0; wd],
                wg: vec![0.0; wd],
            };
        }
        fill_inputs(&mut s.x, members, kind, hd);
        gemm(&self.enc0.op(n, &s.x, inp, wd, Store::SetRelu), &mut s.e1);
        gemm(&self.enc2.op(n, &s.e1, wd, wd, Store::SetRelu), &mut s.e);
        s.glimpse.fill(0.0);
        for row in s.e[..n * wd].chunks_exact(wd) {
            for (g, v) in s.glimpse.iter_mut().zip(row) {
                *g += v;
            }
        }
        for g in s.glimpse.iter_mut() {
            *g /= n as f32;
        }
        gemm(
            &self.w_glimpse.op(1, &s.glimpse, wd, wd, Store::Set),
            &mut s.wg,
        );
        gemm(&self.w_member.op(n, &s.e, wd, wd, Store::Set), &mut s.wm);
        for (score, wm) in scores.iter_mut().zip(s.wm.chunks_exact(wd)).take(n) {
            let mut acc = 0.0;
            for ((v, m), g) in self.v.iter().zip(wm).zip(&s.wg) {
                acc += v * tanh(m + g);
            }
            *score = acc;
        }
    }

    /// The member index with the highest score (ties: the first, as torch's argmax).
    pub fn winner(&self, s: &mut PnseScratch, members: &[Member], kind: SetKind) -> usize {
        let mut sc = [0.0f32; MAX_SET];
        self.scores_with(s, members, kind, &mut sc);
        let mut best = 0;
        for j in 1..members.len() {
            if sc[j] > sc[best] {
                best = j;
            }
        }
        best
    }
}

/// PNSE's intermediates for up to MAX_SET members.
#[derive(Debug, Clone, Default)]
pub struct PnseScratch {
    x: Vec<f32>,
    e1: Vec<f32>,
    e: Vec<f32>,
    wm: Vec<f32>,
    glimpse: Vec<f32>,
    wg: Vec<f32>,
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
