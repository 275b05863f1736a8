//! The intention network f^P (appendix A), `small` size (MLP encoder), as
//! `python/dpcn/nets/intention.py` computes it: encoders, residual block, LSTM cell,
//! one attention layer over the previous messages of the agents of the same env (GRU
//! gates, gated FFN), heads for the intention logits and the next message.
//!
//! One call runs one env's agents (attention never crosses envs); the world runs envs in
//! parallel. The SCRIMP-width `paper` size (conv encoder) is not supported natively.

use super::{exp, relu, sigmoid, sum, tanh, Linear, Weights};
use crate::error::{Error, Result};
use crate::grid::NUM_ACTIONS;
use crate::obs::{OBS_CHANNELS, VEC_LEN};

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
}

/// GTrXL's gate: mixes a sublayer's output y into the residual stream x.
#[derive(Debug, Clone)]
struct Gate {
    wr: Linear,
    ur: Linear,
    wz: Linear,
    uz: Linear,
    wg: Linear,
    ug: Linear,
}

impl Gate {
    fn read(w: &Weights, p: &str, d: usize) -> Result<Gate> {
        Ok(Gate {
            wr: w.linear(&format!("{p}.wr"), d, d, false)?,
            ur: w.linear(&format!("{p}.ur"), d, d, false)?,
            wz: w.linear(&format!("{p}.wz"), d, d, false)?,
            uz: w.linear(&format!("{p}.uz"), d, d, true)?,
            wg: w.linear(&format!("{p}.wg"), d, d, false)?,
            ug: w.linear(&format!("{p}.ug"), d, d, false)?,
        })
    }

    /// (1 - z) x + z tanh(Wg y + Ug (r * x)), r and z sigmoid gates; into `out`.
    fn forward(&self, x: &[f32], y: &[f32], n: usize, out: &mut [f32]) {
        let len = x.len();
        let mut r = vec![0.0; len];
        let mut z = vec![0.0; len];
        self.wr.forward(y, n, &mut r);
        self.ur.forward_add(x, n, &mut r);
        self.wz.forward(y, n, &mut z);
        self.uz.forward_add(x, n, &mut z);
        self.uz.bias_add(&mut z);
        let mut rx = vec![0.0; len];
        for i in 0..len {
            rx[i] = sigmoid(r[i]) * x[i];
        }
        let h = &mut r; // reuse
        self.wg.forward(y, n, h);
        self.ug.forward_add(&rx, n, h);
        for i in 0..len {
            let zi = sigmoid(z[i]);
            out[i] = (1.0 - zi) * x[i] + zi * tanh(h[i]);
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
    lstm_ih: Linear,
    lstm_hh: Linear,
    q: Linear,
    k: Linear,
    v: Linear,
    attn_out: Linear,
    gate1: Gate,
    ln_w: Vec<f32>,
    ln_b: Vec<f32>,
    ffn1: Linear,
    ffn2: Linear,
    gate2: Gate,
    policy: Linear,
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
        let ih = Linear {
            w: w.tensor("lstm.weight_ih", &[4 * l, cfg.width])?,
            b: Some(w.tensor("lstm.bias_ih", &[4 * l])?),
            inp: cfg.width,
            out: 4 * l,
        };
        let hh = Linear {
            w: w.tensor("lstm.weight_hh", &[4 * l, l])?,
            b: Some(w.tensor("lstm.bias_hh", &[4 * l])?),
            inp: l,
            out: 4 * l,
        };
        Ok(IntentionNet {
            obs_enc: w.linear("obs_enc.1", view, cfg.obs_hidden, true)?,
            vec_enc: w.linear("vec_enc.0", cfg.vec_len, cfg.vec_hidden, true)?,
            mix: w.linear("mix", cfg.obs_hidden + cfg.vec_hidden, cfg.width, true)?,
            res0: w.linear("res.0", cfg.width, cfg.width, true)?,
            res2: w.linear("res.2", cfg.width, cfg.width, true)?,
            lstm_ih: ih,
            lstm_hh: hh,
            q: w.linear("q", l, d, true)?,
            k: w.linear("k", cfg.msg_dim, d, true)?,
            v: w.linear("v", cfg.msg_dim, d, true)?,
            attn_out: w.linear("attn_out", d, l, true)?,
            gate1: Gate::read(w, "gate1", l)?,
            ln_w: w.tensor("ffn.0.weight", &[l])?,
            ln_b: w.tensor("ffn.0.bias", &[l])?,
            ffn1: w.linear("ffn.1", l, cfg.ffn, true)?,
            ffn2: w.linear("ffn.3", cfg.ffn, l, true)?,
            gate2: Gate::read(w, "gate2", l)?,
            policy: w.linear("policy", l, NUM_ACTIONS, true)?,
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
    /// intention logits [n, 5] and c_i [n, lstm] (PNSE's input).
    #[allow(clippy::too_many_arguments)]
    pub fn forward(
        &self,
        n: usize,
        obs: &[f32],
        vec: &[f32],
        h: &mut [f32],
        c: &mut [f32],
        msg: &mut [f32],
        logits: &mut [f32],
        hidden: &mut [f32],
    ) {
        let cfg = &self.cfg;
        let (oh, vh, wd, l) = (cfg.obs_hidden, cfg.vec_hidden, cfg.width, cfg.lstm);
        if n == 0 {
            return;
        }
        // encoders and the mix layer
        let mut xo = vec![0.0; n * oh];
        self.obs_enc.forward(obs, n, &mut xo);
        relu(&mut xo);
        let mut xv = vec![0.0; n * vh];
        self.vec_enc.forward(vec, n, &mut xv);
        relu(&mut xv);
        let mut cat = vec![0.0; n * (oh + vh)];
        for i in 0..n {
            cat[i * (oh + vh)..i * (oh + vh) + oh].copy_from_slice(&xo[i * oh..(i + 1) * oh]);
            cat[i * (oh + vh) + oh..(i + 1) * (oh + vh)].copy_from_slice(&xv[i * vh..(i + 1) * vh]);
        }
        let mut x = vec![0.0; n * wd];
        self.mix.forward(&cat, n, &mut x);
        relu(&mut x);
        // residual block: relu(x + W2 relu(W0 x))
        let mut t = vec![0.0; n * wd];
        self.res0.forward(&x, n, &mut t);
        relu(&mut t);
        let mut r = vec![0.0; n * wd];
        self.res2.forward(&t, n, &mut r);
        for i in 0..n * wd {
            x[i] = (x[i] + r[i]).max(0.0);
        }
        // LSTM cell, torch's gate order i, f, g, o
        let mut gates = vec![0.0; n * 4 * l];
        self.lstm_ih.forward(&x, n, &mut gates);
        self.lstm_hh.forward_add(h, n, &mut gates);
        self.lstm_hh.bias_add(&mut gates);
        for a in 0..n {
            let g = &gates[a * 4 * l..(a + 1) * 4 * l];
            for j in 0..l {
                let ig = sigmoid(g[j]);
                let fg = sigmoid(g[l + j]);
                let gg = tanh(g[2 * l + j]);
                let og = sigmoid(g[3 * l + j]);
                let cj = fg * c[a * l + j] + ig * gg;
                c[a * l + j] = cj;
                h[a * l + j] = og * tanh(cj);
            }
        }
        // attention of each agent's h over the previous messages of its env
        let attn = self.attend(n, h, msg);
        let mut y = vec![0.0; n * l];
        self.gate1.forward(h, &attn, n, &mut y);
        // gated FFN: LayerNorm, Linear, ReLU, Linear
        let mut ln = vec![0.0; n * l];
        for a in 0..n {
            let row = &y[a * l..(a + 1) * l];
            let mean = row.iter().sum::<f32>() / l as f32;
            let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / l as f32;
            let inv = 1.0 / (var + 1e-5).sqrt();
            for j in 0..l {
                ln[a * l + j] = (row[j] - mean) * inv * self.ln_w[j] + self.ln_b[j];
            }
        }
        let mut f1 = vec![0.0; n * cfg.ffn];
        self.ffn1.forward(&ln, n, &mut f1);
        relu(&mut f1);
        let mut f2 = vec![0.0; n * l];
        self.ffn2.forward(&f1, n, &mut f2);
        self.gate2.forward(&y, &f2, n, hidden);
        self.policy.forward(hidden, n, logits);
        self.message.forward(hidden, n, msg);
        for m in msg.iter_mut() {
            *m = tanh(*m);
        }
    }

    /// Scaled dot-product attention, all heads, queries from `h`, keys and values from
    /// the previous messages; then the output projection.
    fn attend(&self, n: usize, h: &[f32], msg: &[f32]) -> Vec<f32> {
        let cfg = &self.cfg;
        let (d, hd) = (cfg.heads * cfg.head_dim, cfg.head_dim);
        let mut q = vec![0.0; n * d];
        let mut k = vec![0.0; n * d];
        let mut v = vec![0.0; n * d];
        self.q.forward(h, n, &mut q);
        self.k.forward(msg, n, &mut k);
        self.v.forward(msg, n, &mut v);
        let scale = 1.0 / (hd as f32).sqrt();
        let mut out = vec![0.0; n * d];
        let mut scores = vec![0.0; n * n];
        for head in 0..cfg.heads {
            let off = head * hd;
            // SAFETY: q, k are [n, d] row-major; the head's columns start at `off` and
            // span hd <= d - off; scores is [n, n]. Strides match those layouts.
            unsafe {
                matrixmultiply::sgemm(
                    n,
                    hd,
                    n,
                    scale,
                    q.as_ptr().add(off),
                    d as isize,
                    1,
                    k.as_ptr().add(off),
                    1,
                    d as isize,
                    0.0,
                    scores.as_mut_ptr(),
                    n as isize,
                    1,
                );
            }
            for row in scores.chunks_exact_mut(n) {
                let m = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                for x in row.iter_mut() {
                    *x = exp(*x - m);
                }
                let inv = 1.0 / sum(row);
                for x in row.iter_mut() {
                    *x *= inv;
                }
            }
            // SAFETY: scores [n, n]; v and out [n, d] with the head's columns at `off`.
            unsafe {
                matrixmultiply::sgemm(
                    n,
                    n,
                    hd,
                    1.0,
                    scores.as_ptr(),
                    n as isize,
                    1,
                    v.as_ptr().add(off),
                    d as isize,
                    1,
                    0.0,
                    out.as_mut_ptr().add(off),
                    d as isize,
                    1,
                );
            }
        }
        let mut proj = vec![0.0; n * cfg.lstm];
        self.attn_out.forward(&out, n, &mut proj);
        proj
    }
}
