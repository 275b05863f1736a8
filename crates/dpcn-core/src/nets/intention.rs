//! The intention network f^P (appendix A), `small` size (MLP encoder), as
//! `python/dpcn/nets/intention.py` computes it: encoders, residual block, LSTM cell,
//! one attention layer over the previous messages of the agents of the same env (GRU
//! gates, gated FFN), heads for the intention logits and the next message.
//!
//! One call runs one env's agents (attention never crosses envs); the world runs envs in
//! parallel, and one env's many agents in blocks of rows across its pool
//! (`forward_blocks`). The SCRIMP-width `paper` size (conv encoder) is not supported
//! natively.

use super::gemm::{gemm_with, isa, round_up, Gemm, Isa, Store};
use super::{exp, sigmoid, sum, tanh, Linear, Weights};
use crate::error::{Error, Result};
use crate::grid::NUM_ACTIONS;
use crate::obs::{Guidance, OBS_CHANNELS, VEC_LEN};
use crate::world::{World, WorldConfig};

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IntentionConfig {
    pub fov: usize,
    pub vec_len: usize,
    pub obs_hidden: usize,
    pub vec_hidden: usize,
    pub width: usize,
    pub lstm: usize,
    pub msg_dim: usize,
    pub heads: usize,
    pub head_dim: usize,
    pub ffn: usize,
    /// What its heuristic channels were computed on in training (weights without the
    /// key predate the option: the paper's distance).
    pub guidance: Guidance,
}

/// GTrXL's gate, mixing a sublayer's output y into the residual stream x, as two
/// products over the concatenated input [y | x]: `rz` gives [r | z] (Wr y + Ur x and
/// Wz y + Uz x + b), then `g` gives Wg y + Ug (sigmoid(r) * x) from [y | sigmoid(r) x].
#[derive(Debug, Clone)]
struct Gate {
    rz: Linear,
    g: Linear,
}

impl Gate {
    fn read(w: &Weights, p: &str, d: usize) -> Result<Gate> {
        let lin = |name: &str, bias| w.linear(&format!("{p}.{name}"), d, d, bias);
        let (wr, ur, wz, uz) = (
            lin("wr", false)?,
            lin("ur", false)?,
            lin("wz", false)?,
            lin("uz", true)?,
        );
        let (wg, ug) = (lin("wg", false)?, lin("ug", false)?);
        Ok(Gate {
            rz: Linear::blocks(&[&[Some(&wr), Some(&ur)], &[Some(&wz), Some(&uz)]]),
            g: Linear::blocks(&[&[Some(&wg), Some(&ug)]]),
        })
    }

    /// `xy` [n, 2l] holds [y | x] on entry (its x half is overwritten); `x` [n, l] is x
    /// again. out = (1 - z) x + z tanh(g), r and z sigmoid gates.
    #[inline(always)]
    fn forward<const W: bool, const F: bool>(
        &self,
        n: usize,
        xy: &mut [f32],
        x: &[f32],
        rz: &mut [f32],
        g: &mut [f32],
        out: &mut [f32],
    ) {
        let l = self.g.out;
        gemm_with::<W, F>(&self.rz.op(n, xy, 2 * l, 2 * l, Store::Set), rz);
        for ((xy, rz), x) in xy
            .chunks_exact_mut(2 * l)
            .zip(rz.chunks_exact(2 * l))
            .zip(x.chunks_exact(l))
        {
            for ((rx, r), x) in xy[l..].iter_mut().zip(&rz[..l]).zip(x) {
                *rx = sigmoid(*r) * x;
            }
        }
        gemm_with::<W, F>(&self.g.op(n, xy, 2 * l, l, Store::Set), g);
        for (((o, x), rz), g) in out
            .chunks_exact_mut(l)
            .zip(x.chunks_exact(l))
            .zip(rz.chunks_exact(2 * l))
            .zip(g.chunks_exact(l))
        {
            for (((o, x), z), g) in o.iter_mut().zip(x).zip(&rz[l..]).zip(g) {
                let z = sigmoid(*z);
                *o = (1.0 - z) * x + z * tanh(*g);
            }
        }
    }
}

#[derive(Debug, Clone)]
pub struct IntentionNet {
    pub cfg: IntentionConfig,
    obs_enc: Linear,
    vec_enc: Linear,
    mix: Linear,
    res0: Linear,
    res2: Linear,
    /// [W_ih | W_hh] over [x | h], bias b_ih + b_hh
    lstm: Linear,
    /// q pre-scaled by 1 / sqrt(head_dim) (a power of two for the shipped sizes)
    q: Linear,
    /// [k; v] over the messages
    kv: Linear,
    attn_out: Linear,
    gate1: Gate,
    ln_w: Vec<f32>,
    ln_b: Vec<f32>,
    ffn1: Linear,
    ffn2: Linear,
    gate2: Gate,
    policy: Linear,
    /// the critic (stage-1 training only; exports always carry it)
    value: Option<Linear>,
    message: Linear,
}

/// Per-agent recurrent state (h, c, and the message m sent at the previous step), kept
/// by the caller (the world keeps one per agent, zeroed at each env's reset).
#[derive(Debug, Clone, Default)]
pub struct IntentionState {
    pub h: Vec<f32>,
    pub c: Vec<f32>,
    pub msg: Vec<f32>,
}

impl IntentionState {
    pub fn zeros(cfg: &IntentionConfig, agents: usize) -> IntentionState {
        IntentionState {
            h: vec![0.0; agents * cfg.lstm],
            c: vec![0.0; agents * cfg.lstm],
            msg: vec![0.0; agents * cfg.msg_dim],
        }
    }
}

impl IntentionNet {
    pub fn read(path: &str) -> Result<IntentionNet> {
        IntentionNet::from_weights(&Weights::read(path)?)
    }

    pub fn from_weights(w: &Weights) -> Result<IntentionNet> {
        w.expect_kind("intention")?;
        let encoder = w.config_str("encoder")?;
        if encoder != "mlp" {
            return Err(Error::config(
                "weights",
                &w.file,
                format!("encoder '{encoder}' has no native implementation (only 'mlp', the small size); use --engine torch"),
            ));
        }
        let cfg = IntentionConfig {
            fov: w.config_usize("fov")?,
            vec_len: w.config_usize("vec_len")?,
            obs_hidden: w.config_usize("obs_hidden")?,
            vec_hidden: w.config_usize("vec_hidden")?,
            width: w.config_usize("width")?,
            lstm: w.config_usize("lstm")?,
            msg_dim: w.config_usize("msg_dim")?,
            heads: w.config_usize("heads")?,
            head_dim: w.config_usize("head_dim")?,
            ffn: w.config_usize("ffn")?,
            guidance: match w.config.get("guidance") {
                None => Guidance::Distance,
                Some(_) => Guidance::parse(&w.config_str("guidance")?)
                    .map_err(|e| Error::config("weights", &w.file, e.to_string()))?,
            },
        };
        if cfg.vec_len != VEC_LEN {
            return Err(Error::config(
                "weights",
                &w.file,
                format!(
                    "network expects vectors of {} fields, the engine writes {VEC_LEN}",
                    cfg.vec_len
                ),
            ));
        }
        let view = OBS_CHANNELS * cfg.fov * cfg.fov;
        let d = cfg.heads * cfg.head_dim;
        let l = cfg.lstm;
        let ih = Linear::from_torch(
            &w.tensor("lstm.weight_ih", &[4 * l, cfg.width])?,
            Some(&w.tensor("lstm.bias_ih", &[4 * l])?),
            cfg.width,
            4 * l,
        );
        let hh = Linear::from_torch(
            &w.tensor("lstm.weight_hh", &[4 * l, l])?,
            Some(&w.tensor("lstm.bias_hh", &[4 * l])?),
            l,
            4 * l,
        );
        let k = w.linear("k", cfg.msg_dim, d, true)?;
        let v = w.linear("v", cfg.msg_dim, d, true)?;
        Ok(IntentionNet {
            obs_enc: w.linear("obs_enc.1", view, cfg.obs_hidden, true)?,
            vec_enc: w.linear("vec_enc.0", cfg.vec_len, cfg.vec_hidden, true)?,
            mix: w.linear("mix", cfg.obs_hidden + cfg.vec_hidden, cfg.width, true)?,
            res0: w.linear("res.0", cfg.width, cfg.width, true)?,
            res2: w.linear("res.2", cfg.width, cfg.width, true)?,
            lstm: Linear::blocks(&[&[Some(&ih), Some(&hh)]]),
            q: w.linear("q", l, d, true)?
                .scaled(1.0 / (cfg.head_dim as f32).sqrt()),
            kv: Linear::blocks(&[&[Some(&k)], &[Some(&v)]]),
            attn_out: w.linear("attn_out", d, l, true)?,
            gate1: Gate::read(w, "gate1", l)?,
            ln_w: w.tensor("ffn.0.weight", &[l])?,
            ln_b: w.tensor("ffn.0.bias", &[l])?,
            ffn1: w.linear("ffn.1", l, cfg.ffn, true)?,
            ffn2: w.linear("ffn.3", cfg.ffn, l, true)?,
            gate2: Gate::read(w, "gate2", l)?,
            policy: w.linear("policy", l, NUM_ACTIONS, true)?,
            value: if w.has("value.weight") {
                Some(w.linear("value", l, 1, true)?)
            } else {
                None
            },
            message: w.linear("message", l, cfg.msg_dim, true)?,
            cfg,
        })
    }

    pub fn obs_len(&self) -> usize {
        OBS_CHANNELS * self.cfg.fov * self.cfg.fov
    }

    /// One timestep for the `n` agents of one env.
    ///
    /// `obs` [n, 8*F*F], `vec` [n, V]; `h`, `c` [n, lstm] and `msg` [n, msg_dim] are the
    /// state before the step and are overwritten with the state after it. Writes the
    /// intention logits [n, 5], c_i [n, lstm] (PNSE's input) and, when asked for, the
    /// critic's value [n] (an error if the weights have none). `scratch` is sized on
    /// first use for n agents and reused (no allocation while n stays the same).
    #[allow(clippy::too_many_arguments)]
    pub fn forward(
        &self,
        scratch: &mut IntentionScratch,
        n: usize,
        obs: &[f32],
        vec: &[f32],
        h: &mut [f32],
        c: &mut [f32],
        msg: &mut [f32],
        logits: &mut [f32],
        hidden: &mut [f32],
        value: Option<&mut [f32]>,
    ) {
        let cfg = &self.cfg;
        assert!(
            value
                .as_ref()
                .is_none_or(|v| v.len() == n && self.value.is_some()),
            "IntentionNet::forward: value buffer of the wrong size, or no value head"
        );
        assert!(
            obs.len() == n * self.obs_len()
                && vec.len() == n * cfg.vec_len
                && h.len() == n * cfg.lstm
                && c.len() == n * cfg.lstm
                && msg.len() == n * cfg.msg_dim
                && logits.len() == n * NUM_ACTIONS
                && hidden.len() == n * cfg.lstm,
            "IntentionNet::forward: buffer sizes disagree with n = {n}"
        );
        if n == 0 {
            return;
        }
        let io = Io {
            obs,
            vec,
            h,
            c,
            msg,
            logits,
            hidden,
            value,
        };
        self.forward_blocks(scratch, n, ROW_BLOCK, io);
    }

    /// [`IntentionNet::forward`] in blocks of at most `block` agents' rows. Only the
    /// attention mixes agents, and it reads their previous messages alone: those become
    /// keys and values first, then each block's rows run the whole pass on their own
    /// (inside a pool, blocks go across its threads: `rayon::current_thread_index`).
    /// Every output element is the same sum in the same order whatever the blocks
    /// (`gemm.rs`), so results are bit-identical at any block size or thread count.
    pub(crate) fn forward_blocks(
        &self,
        scratch: &mut IntentionScratch,
        n: usize,
        block: usize,
        io: Io,
    ) {
        let cfg = &self.cfg;
        scratch.ensure(cfg, n, block);
        let IntentionScratch { keys, blocks, .. } = scratch;
        self.keys(n, io.msg, keys);
        let keys = &*keys;
        let (per, v, l, m) = (self.obs_len(), cfg.vec_len, cfg.lstm, cfg.msg_dim);
        let Io {
            obs,
            vec,
            h,
            c,
            msg,
            logits,
            hidden,
            value,
        } = io;
        let mut value = value.map(|x| x.chunks_mut(block));
        let mut parts = Vec::with_capacity(blocks.len());
        for (k, (((((((o, vv), h), c), msg), lg), hd), s)) in obs
            .chunks(block * per)
            .zip(vec.chunks(block * v))
            .zip(h.chunks_mut(block * l))
            .zip(c.chunks_mut(block * l))
            .zip(msg.chunks_mut(block * m))
            .zip(logits.chunks_mut(block * NUM_ACTIONS))
            .zip(hidden.chunks_mut(block * l))
            .zip(blocks.iter_mut())
            .enumerate()
        {
            let rows = block.min(n - k * block);
            let value = value.as_mut().and_then(|it| it.next());
            let io = Io {
                obs: o,
                vec: vv,
                h,
                c,
                msg,
                logits: lg,
                hidden: hd,
                value,
            };
            parts.push((rows, io, s));
        }
        let run = |(rows, io, s): (usize, Io, &mut RowScratch)| self.rows(rows, n, io, keys, s);
        if parts.len() > 1 && rayon::current_thread_index().is_some() {
            use rayon::prelude::*;
            parts.into_par_iter().for_each(run);
        } else {
            parts.into_iter().for_each(run);
        }
    }

    /// Keys and values of every agent's previous message, per head: K_h^T [hd, np] and
    /// V_h [n, hp] (padding stays zero from `ensure`).
    #[inline(always)]
    fn keys_impl<const W: bool, const F: bool>(&self, n: usize, msg: &[f32], s: &mut Keys) {
        let cfg = &self.cfg;
        let (d, hd) = (cfg.heads * cfg.head_dim, cfg.head_dim);
        let (np, hp) = (round_up(n), round_up(hd));
        gemm_with::<W, F>(
            &self.kv.op(n, msg, cfg.msg_dim, 2 * d, Store::Set),
            &mut s.kv,
        );
        for head in 0..cfg.heads {
            let off = head * hd;
            let kt = &mut s.kt[head * hd * np..(head + 1) * hd * np];
            let vh = &mut s.vh[head * n * hp..(head + 1) * n * hp];
            for (a, kv) in s.kv.chunks_exact(2 * d).enumerate() {
                for j in 0..hd {
                    kt[j * np + a] = kv[off + j];
                }
                vh[a * hp..a * hp + hd].copy_from_slice(&kv[d + off..d + off + hd]);
            }
        }
    }

    /// `keys_impl` and `rows_impl` in the best compiled variant (`gemm::isa`).
    fn keys(&self, n: usize, msg: &[f32], s: &mut Keys) {
        match isa() {
            // SAFETY: isa() returned these only where the CPU has the features.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { self.keys_avx512(n, msg, s) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { self.keys_avx2(n, msg, s) },
            _ => self.keys_impl::<false, false>(n, msg, s),
        }
    }

    fn rows(&self, n: usize, agents: usize, io: Io, keys: &Keys, s: &mut RowScratch) {
        match isa() {
            // SAFETY: as in `keys`.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { self.rows_avx512(n, agents, io, keys, s) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { self.rows_avx2(n, agents, io, keys, s) },
            _ => self.rows_impl::<false, false>(n, agents, io, keys, s),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
    unsafe fn keys_avx512(&self, n: usize, msg: &[f32], s: &mut Keys) {
        self.keys_impl::<true, true>(n, msg, s)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn keys_avx2(&self, n: usize, msg: &[f32], s: &mut Keys) {
        self.keys_impl::<false, true>(n, msg, s)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
    unsafe fn rows_avx512(&self, n: usize, agents: usize, io: Io, keys: &Keys, s: &mut RowScratch) {
        self.rows_impl::<true, true>(n, agents, io, keys, s)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn rows_avx2(&self, n: usize, agents: usize, io: Io, keys: &Keys, s: &mut RowScratch) {
        self.rows_impl::<false, true>(n, agents, io, keys, s)
    }

    /// The forward pass of `n` agents' rows against the keys of all `agents`, inlined
    /// into each instruction set's variant (`W`, `F`: see `gemm_with`). Concatenations
    /// are column ranges of one buffer, written in place by the products before them.
    #[inline(always)]
    fn rows_impl<const W: bool, const F: bool>(
        &self,
        n: usize,
        agents: usize,
        io: Io,
        keys: &Keys,
        s: &mut RowScratch,
    ) {
        let cfg = &self.cfg;
        let (oh, vh, wd, l) = (cfg.obs_hidden, cfg.vec_hidden, cfg.width, cfg.lstm);
        let Io {
            obs,
            vec,
            h,
            c,
            msg,
            logits,
            hidden,
            value,
        } = io;
        // encoders into [xo | xv], the mix layer into the LSTM input [x | h]
        let (cat, lin) = (oh + vh, wd + l);
        let view = self.obs_len();
        gemm_with::<W, F>(
            &self.obs_enc.op(n, obs, view, cat, Store::SetRelu),
            &mut s.cat,
        );
        gemm_with::<W, F>(
            &self.vec_enc.op(n, vec, cfg.vec_len, cat, Store::SetRelu),
            &mut s.cat[oh..],
        );
        gemm_with::<W, F>(
            &self.mix.op(n, &s.cat, cat, lin, Store::SetRelu),
            &mut s.lin,
        );
        // residual block: x = relu(x + W2 relu(W0 x) + b2)
        gemm_with::<W, F>(&self.res0.op(n, &s.lin, lin, wd, Store::SetRelu), &mut s.t);
        gemm_with::<W, F>(&self.res2.op(n, &s.t, wd, lin, Store::AddRelu), &mut s.lin);
        // LSTM cell, torch's gate order i, f, g, o
        for (row, h) in s.lin.chunks_exact_mut(lin).zip(h.chunks_exact(l)) {
            row[wd..].copy_from_slice(h);
        }
        gemm_with::<W, F>(
            &self.lstm.op(n, &s.lin, lin, 4 * l, Store::Set),
            &mut s.gates,
        );
        for ((g, c), h) in s
            .gates
            .chunks_exact(4 * l)
            .zip(c.chunks_exact_mut(l))
            .zip(h.chunks_exact_mut(l))
        {
            let (gi, rest) = g.split_at(l);
            let (gf, rest) = rest.split_at(l);
            let (gg, go) = rest.split_at(l);
            for (((((c, h), i), f), g), o) in c.iter_mut().zip(h).zip(gi).zip(gf).zip(gg).zip(go) {
                let cj = sigmoid(*f) * *c + sigmoid(*i) * tanh(*g);
                *c = cj;
                *h = sigmoid(*o) * tanh(cj);
            }
        }
        // attention, its projection into [y | x] of gate1
        self.attend::<W, F>(n, agents, h, keys, s);
        gemm_with::<W, F>(
            &self
                .attn_out
                .op(n, &s.att, cfg.heads * cfg.head_dim, 2 * l, Store::Set),
            &mut s.xy,
        );
        for (row, h) in s.xy.chunks_exact_mut(2 * l).zip(h.chunks_exact(l)) {
            row[l..].copy_from_slice(h);
        }
        self.gate1
            .forward::<W, F>(n, &mut s.xy, h, &mut s.rz, &mut s.g, &mut s.y1);
        // gated FFN: LayerNorm, Linear, ReLU, Linear
        for ((ln, y), xy) in
            s.ln.chunks_exact_mut(l)
                .zip(s.y1.chunks_exact(l))
                .zip(s.xy.chunks_exact_mut(2 * l))
        {
            let mean = sum(y) / l as f32;
            let mut var = [0.0f32; 8];
            for (k, v) in y.iter().enumerate() {
                var[k % 8] += (v - mean) * (v - mean);
            }
            let inv = 1.0 / (sum(&var) / l as f32 + 1e-5).sqrt();
            for (((o, v), w), b) in ln.iter_mut().zip(y).zip(&self.ln_w).zip(&self.ln_b) {
                *o = (v - mean) * inv * w + b;
            }
            xy[l..].copy_from_slice(y);
        }
        gemm_with::<W, F>(
            &self.ffn1.op(n, &s.ln, l, cfg.ffn, Store::SetRelu),
            &mut s.f1,
        );
        gemm_with::<W, F>(
            &self.ffn2.op(n, &s.f1, cfg.ffn, 2 * l, Store::Set),
            &mut s.xy,
        );
        self.gate2
            .forward::<W, F>(n, &mut s.xy, &s.y1, &mut s.rz, &mut s.g, hidden);
        gemm_with::<W, F>(
            &self.policy.op(n, hidden, l, NUM_ACTIONS, Store::Set),
            logits,
        );
        if let (Some(head), Some(value)) = (&self.value, value) {
            gemm_with::<W, F>(&head.op(n, hidden, l, 1, Store::Set), value);
        }
        gemm_with::<W, F>(&self.message.op(n, hidden, l, cfg.msg_dim, Store::Set), msg);
        for m in msg.iter_mut() {
            *m = tanh(*m);
        }
    }

    /// Scaled dot-product attention, all heads, queries from `h` of `n` rows (the scale
    /// is in q's weights) over the keys and values of all `agents`; into `s.att` [n, d].
    #[inline(always)]
    fn attend<const W: bool, const F: bool>(
        &self,
        n: usize,
        agents: usize,
        h: &[f32],
        keys: &Keys,
        s: &mut RowScratch,
    ) {
        let cfg = &self.cfg;
        let (d, hd) = (cfg.heads * cfg.head_dim, cfg.head_dim);
        let (np, hp) = (round_up(agents), round_up(hd));
        gemm_with::<W, F>(&self.q.op(n, h, cfg.lstm, d, Store::Set), &mut s.q);
        for head in 0..cfg.heads {
            let off = head * hd;
            let scores = Gemm {
                rows: n,
                k: hd,
                cols: agents,
                cols_pad: np,
                x: &s.q[off..],
                ldx: d,
                wt: &keys.kt[head * hd * np..],
                ldw: np,
                b: &[],
                ldy: np,
                store: Store::Set,
            };
            gemm_with::<W, F>(&scores, &mut s.scores);
            for row in s.scores.chunks_exact_mut(np).take(n) {
                let row = &mut row[..agents];
                let m = max(row);
                for x in row.iter_mut() {
                    *x = exp(*x - m);
                }
                let inv = 1.0 / sum(row);
                for x in row.iter_mut() {
                    *x *= inv;
                }
            }
            let weighted = Gemm {
                rows: n,
                k: agents,
                cols: hd,
                cols_pad: hp,
                x: &s.scores,
                ldx: np,
                wt: &keys.vh[head * agents * hp..],
                ldw: hp,
                b: &[],
                ldy: d,
                store: Store::Set,
            };
            gemm_with::<W, F>(&weighted, &mut s.att[off..]);
        }
    }
}

/// Buffers on the global agent axis of a world (A agents over all envs, env-major as
/// the world orders them): inputs `obs` [A, 8*F*F], `vec` [A, V]; state `h`, `c`
/// [A, lstm], `msg` [A, msg_dim] read and overwritten; outputs `logits` [A, 5],
/// `value` [A], `hidden` [A, lstm].
pub struct WorldIo<'a> {
    pub obs: &'a [f32],
    pub vec: &'a [f32],
    pub h: &'a mut [f32],
    pub c: &'a mut [f32],
    pub msg: &'a mut [f32],
    pub logits: &'a mut [f32],
    pub value: &'a mut [f32],
    pub hidden: &'a mut [f32],
}

impl IntentionNet {
    /// One timestep of every env of `world` (stage-1 collection: the student's forward
    /// without torch), envs in parallel on the world's threads, each env's agents
    /// attending only to each other. `scratch` holds one entry per env (resized here).
    /// Results do not depend on the thread count: each env is one sequential forward.
    pub fn forward_world(
        &self,
        world: &mut World,
        scratch: &mut Vec<IntentionScratch>,
        io: WorldIo,
    ) -> Result<()> {
        let cfg = &self.cfg;
        let a = *world.offsets.last().unwrap_or(&0);
        let (per, l, m) = (self.obs_len(), cfg.lstm, cfg.msg_dim);
        for (name, len, want) in [
            ("obs", io.obs.len(), a * per),
            ("vec", io.vec.len(), a * cfg.vec_len),
            ("h", io.h.len(), a * l),
            ("c", io.c.len(), a * l),
            ("msg", io.msg.len(), a * m),
            ("logits", io.logits.len(), a * NUM_ACTIONS),
            ("value", io.value.len(), a),
            ("hidden", io.hidden.len(), a * l),
        ] {
            if len != want {
                return Err(Error::Shape {
                    name: name.into(),
                    expected: want,
                    actual: len,
                });
            }
        }
        if self.value.is_none() {
            return Err(Error::config(
                "weights",
                "value",
                "these weights have no value head (value.weight): export them again",
            ));
        }
        check_world(cfg, &world.cfg)?;
        scratch.resize_with(world.num_envs(), IntentionScratch::default);
        // One disjoint set of slices per env, handed to the env's worker via a lock it
        // alone takes.
        let WorldIo {
            obs,
            vec,
            mut h,
            mut c,
            mut msg,
            mut logits,
            mut value,
            mut hidden,
        } = io;
        let mut parts = Vec::with_capacity(world.num_envs());
        let offsets = world.offsets.clone();
        for (w, s) in offsets.windows(2).zip(scratch.iter_mut()) {
            let n = w[1] - w[0];
            fn take<'b>(buf: &mut &'b mut [f32], len: usize) -> &'b mut [f32] {
                let (head, tail) = std::mem::take(buf).split_at_mut(len);
                *buf = tail;
                head
            }
            parts.push(std::sync::Mutex::new((
                s,
                n,
                &obs[w[0] * per..w[1] * per],
                &vec[w[0] * cfg.vec_len..w[1] * cfg.vec_len],
                take(&mut h, n * l),
                take(&mut c, n * l),
                take(&mut msg, n * m),
                take(&mut logits, n * NUM_ACTIONS),
                take(&mut value, n),
                take(&mut hidden, n * l),
            )));
        }
        world.par_envs(|env, _| {
            let mut g = parts[env.index].lock().expect("one env, one lock holder");
            let (s, n, obs, vec, h, c, msg, logits, value, hidden) = &mut *g;
            self.forward(s, *n, obs, vec, h, c, msg, logits, hidden, Some(value));
            Ok(())
        })
    }
}

/// The caller's buffers of one forward call.
pub(crate) struct Io<'a> {
    pub(crate) obs: &'a [f32],
    pub(crate) vec: &'a [f32],
    pub(crate) h: &'a mut [f32],
    pub(crate) c: &'a mut [f32],
    pub(crate) msg: &'a mut [f32],
    pub(crate) logits: &'a mut [f32],
    pub(crate) hidden: &'a mut [f32],
    pub(crate) value: Option<&'a mut [f32]>,
}

/// The largest value, with independent lanes so it vectorizes (f32::max's NaN rules
/// and a single running maximum don't).
#[inline(always)]
fn max(x: &[f32]) -> f32 {
    let mut acc = [f32::NEG_INFINITY; 16];
    let chunks = x.chunks_exact(16);
    let rest = chunks.remainder();
    for c in chunks {
        for k in 0..16 {
            acc[k] = if c[k] > acc[k] { c[k] } else { acc[k] };
        }
    }
    let mut m = f32::NEG_INFINITY;
    for &v in acc.iter().chain(rest) {
        m = if v > m { v } else { m };
    }
    m
}

/// Agents per block of [`IntentionNet::forward`]: a block's attention scores (its rows
/// over all agents) stay small, and ten thousand agents make 40 blocks to share out.
pub const ROW_BLOCK: usize = 256;

/// Every intermediate of one env's forward pass, sized for its agents once: the keys of
/// all agents and one scratch per block of rows.
#[derive(Debug, Clone, Default)]
pub struct IntentionScratch {
    n: usize,
    block: usize,
    keys: Keys,
    blocks: Vec<RowScratch>,
}

/// Every agent's keys and values, per head (`keys_impl`).
#[derive(Debug, Clone, Default)]
struct Keys {
    kv: Vec<f32>,
    kt: Vec<f32>,
    vh: Vec<f32>,
}

/// The intermediates of one block's rows.
#[derive(Debug, Clone, Default)]
struct RowScratch {
    cat: Vec<f32>,
    lin: Vec<f32>,
    t: Vec<f32>,
    gates: Vec<f32>,
    q: Vec<f32>,
    scores: Vec<f32>,
    att: Vec<f32>,
    xy: Vec<f32>,
    rz: Vec<f32>,
    g: Vec<f32>,
    y1: Vec<f32>,
    ln: Vec<f32>,
    f1: Vec<f32>,
}

impl IntentionScratch {
    fn ensure(&mut self, cfg: &IntentionConfig, n: usize, block: usize) {
        if self.n == n && self.block == block && !self.blocks.is_empty() {
            return;
        }
        let (l, d) = (cfg.lstm, cfg.heads * cfg.head_dim);
        let (np, hp) = (round_up(n), round_up(cfg.head_dim));
        let z = |len: usize| vec![0.0f32; len];
        let rows = |r: usize| RowScratch {
            cat: z(r * (cfg.obs_hidden + cfg.vec_hidden)),
            lin: z(r * (cfg.width + l)),
            t: z(r * cfg.width),
            gates: z(r * 4 * l),
            q: z(r * d),
            scores: z(r * np),
            att: z(r * d),
            xy: z(r * 2 * l),
            rz: z(r * 2 * l),
            g: z(r * l),
            y1: z(r * l),
            ln: z(r * l),
            f1: z(r * cfg.ffn),
        };
        *self = IntentionScratch {
            n,
            block,
            keys: Keys {
                kv: z(n * 2 * d),
                kt: z(cfg.heads * cfg.head_dim * np),
                vh: z(cfg.heads * n * hp),
            },
            blocks: (0..n.div_ceil(block))
                .map(|k| rows(block.min(n - k * block)))
                .collect(),
        };
    }
}

/// The world's observations are the ones the network was trained on: its field of view
/// and what its heuristic channels are computed on.
pub fn check_world(net: &IntentionConfig, world: &WorldConfig) -> Result<()> {
    if world.fov != net.fov {
        return Err(Error::config(
            "fov",
            world.fov,
            format!("the intention network was trained with fov {}", net.fov),
        ));
    }
    if world.guidance != net.guidance {
        return Err(Error::config(
            "guidance",
            world.guidance.name(),
            format!(
                "the intention network was trained with guidance '{}' (its heuristic channels); build the envs with that guidance",
                net.guidance.name()
            ),
        ));
    }
    Ok(())
}
