//! Native inference of the two learned parts of DPCN: the intention network
//! f^P (appendix A) and PNSE (appendix B), read from `.safetensors` files that
//! `dpcn export-weights` writes from the PyTorch checkpoints.
//!
//! The networks are small (194k and 17k parameters), so at the batch sizes of a MAPF
//! step (tens to hundreds of agents per env) the cost is per-call overhead, not
//! arithmetic: running them here, on the same threads as the world and without a round
//! trip to Python per negotiation round, is what makes the full planner fast. Dense
//! layers are one register-tiled kernel over weights laid out once at load (`gemm`),
//! compiled per instruction set; everything else is plain loops over rows, written so
//! they vectorize in those same variants.
//!
//! Layout mirrors `python/dpcn/nets/{intention,pnse}.py` exactly, weight names included,
//! and parity with torch is tested from Python (`tests/test_native.py`).

#[cfg(test)]
mod forward_tests;
pub mod gemm;
pub mod intention;
pub mod lacam_shield;
pub mod planner;
pub mod pnse;
#[cfg(test)]
mod shield_tests;
pub mod shield_ties;
pub mod weights;

use gemm::{Gemm, Store};
pub use intention::{IntentionConfig, IntentionNet, IntentionScratch, IntentionState};
pub use planner::NativePlanner;
pub use pnse::{Pnse, PnseConfig, MEMBER_FEATURES};
pub use weights::Weights;

/// A dense layer y = x W^T + b, laid out once at load for the kernel: W^T [inp, pad]
/// row-major (torch stores W [out, inp]), columns padded with zeros to `pad`, a multiple
/// of [`gemm::LANES`]; the bias padded likewise (zeros where the layer has none).
#[derive(Debug, Clone)]
pub struct Linear {
    pub wt: Vec<f32>,
    pub b: Vec<f32>,
    pub inp: usize,
    pub out: usize,
    pub pad: usize,
}

impl Linear {
    /// From torch's layout: `w` [out, inp] row-major, `b` [out].
    pub fn from_torch(w: &[f32], b: Option<&[f32]>, inp: usize, out: usize) -> Linear {
        assert_eq!(w.len(), out * inp);
        let pad = gemm::round_up(out);
        let mut wt = vec![0.0; inp * pad];
        for o in 0..out {
            for k in 0..inp {
                wt[k * pad + o] = w[o * inp + k];
            }
        }
        let mut bias = vec![0.0; pad];
        if let Some(b) = b {
            bias[..out].copy_from_slice(b);
        }
        Linear {
            wt,
            b: bias,
            inp,
            out,
            pad,
        }
    }

    /// Several layers as one: `blocks[i][j]` maps input group j to output group i, so
    /// y = [y_0 | y_1 | ..] with y_i = sum_j x_j W_ij^T + sum_j b_ij over x = [x_0 | x_1 | ..]
    /// (`None`: a zero block). One product instead of several, same sums up to the order
    /// of the bias additions.
    pub fn blocks(blocks: &[&[Option<&Linear>]]) -> Linear {
        let ncols = blocks[0].len();
        let width = |j: usize| {
            blocks
                .iter()
                .find_map(|row| row[j].map(|l| l.inp))
                .expect("every input group has a layer")
        };
        let height = |row: &[Option<&Linear>]| {
            row.iter()
                .find_map(|l| l.map(|l| l.out))
                .expect("every output group has a layer")
        };
        let inp: usize = (0..ncols).map(width).sum();
        let out: usize = blocks.iter().map(|r| height(r)).sum();
        let pad = gemm::round_up(out);
        let mut wt = vec![0.0; inp * pad];
        let mut b = vec![0.0; pad];
        let mut o0 = 0;
        for row in blocks {
            assert_eq!(row.len(), ncols);
            let h = height(row);
            let mut k0 = 0;
            for (j, l) in row.iter().enumerate() {
                if let Some(l) = l {
                    assert!(l.out == h && l.inp == width(j), "block sizes disagree");
                    for k in 0..l.inp {
                        wt[(k0 + k) * pad + o0..(k0 + k) * pad + o0 + h]
                            .copy_from_slice(&l.wt[k * l.pad..k * l.pad + h]);
                    }
                    for o in 0..h {
                        b[o0 + o] += l.b[o];
                    }
                }
                k0 += width(j);
            }
            o0 += h;
        }
        Linear {
            wt,
            b,
            inp,
            out,
            pad,
        }
    }

    /// The same layer times `s` (weights and bias).
    pub fn scaled(mut self, s: f32) -> Linear {
        self.wt.iter_mut().for_each(|v| *v *= s);
        self.b.iter_mut().for_each(|v| *v *= s);
        self
    }

    /// The product's description: `rows` rows of x (stride `ldx`) into y (stride `ldy`).
    #[inline(always)]
    pub fn op<'a>(
        &'a self,
        rows: usize,
        x: &'a [f32],
        ldx: usize,
        ldy: usize,
        store: Store,
    ) -> Gemm<'a> {
        Gemm {
            rows,
            k: self.inp,
            cols: self.out,
            cols_pad: self.pad,
            x,
            ldx,
            wt: &self.wt,
            ldw: self.pad,
            b: &self.b,
            ldy,
            store,
        }
    }

    /// `x` [n, inp] row-major into `y` [n, out] (overwritten), with the bias.
    pub fn forward(&self, x: &[f32], n: usize, y: &mut [f32]) {
        gemm::gemm(&self.op(n, x, self.inp, self.out, Store::Set), y);
    }
}

/// e^x to about 2 ulp (Cephes' expf: range reduction to [-ln2/2, ln2/2], a degree-5
/// polynomial, the exponent put in by bit arithmetic). Branch-free, so the loops that
/// call it vectorize: at these network sizes the transcendental functions of the LSTM,
/// the gates and the attention softmax cost more than the matrix products with libm's
/// scalar `expf`.
#[inline(always)]
pub(crate) fn exp(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    // round to nearest by the 1.5 * 2^23 trick (no SSE4.1 `round` needed)
    const MAGIC: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 88.0);
    let n = (x * LOG2E + MAGIC) - MAGIC;
    let r = x - n * 0.693_359_4 - n * -2.121_944_4e-4;
    let p = ((((1.987_569_1e-4 * r + 1.398_199_9e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2) * r
        + 1.666_666_5e-1)
        * r
        + 0.5;
    let y = p * r * r + r + 1.0;
    // SAFETY: after the clamp, n is an integer in [-126, 127]: in range of i32, and the
    // unchecked cast is what lets this vectorize (`as` adds NaN/saturation branches).
    let e = unsafe { n.to_int_unchecked::<i32>() };
    f32::from_bits(((e + 127) << 23) as u32) * y
}

/// Sum with 8 independent accumulators, so the loop vectorizes (a single running sum
/// is a serial chain of dependent adds).
#[inline]
pub(crate) fn sum(x: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let chunks = x.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for k in 0..8 {
            acc[k] += c[k];
        }
    }
    acc.iter().sum::<f32>() + rest.iter().sum::<f32>()
}

#[inline(always)]
pub(crate) fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp(-x))
}

#[inline(always)]
pub(crate) fn tanh(x: f32) -> f32 {
    // 2 sigmoid(2x) - 1: absolute error ~1e-7 everywhere, which is what parity needs
    2.0 / (1.0 + exp(-2.0 * x)) - 1.0
}

/// Softmax of `logits` into `out` (same length), numerically stable.
pub fn softmax(logits: &[f32], out: &mut [f32]) {
    let m = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut s = 0.0;
    for (o, &l) in out.iter_mut().zip(logits) {
        *o = (l - m).exp();
        s += *o;
    }
    for o in out.iter_mut() {
        *o /= s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn torch_layer(inp: usize, out: usize, seed: usize) -> (Vec<f32>, Vec<f32>) {
        let w = (0..inp * out)
            .map(|k| (((k + seed) * 37 % 11) as f32 - 5.0) / 7.0)
            .collect();
        let b = (0..out).map(|k| (k + seed) as f32 * 0.25 - 0.5).collect();
        (w, b)
    }

    fn plain(w: &[f32], b: &[f32], x: &[f32], inp: usize, out: usize) -> Vec<f32> {
        let n = x.len() / inp;
        let mut y = vec![0.0; n * out];
        for i in 0..n {
            for o in 0..out {
                y[i * out + o] = b[o]
                    + (0..inp)
                        .map(|k| x[i * inp + k] * w[o * inp + k])
                        .sum::<f32>();
            }
        }
        y
    }

    #[test]
    fn linear_matches_a_plain_loop() {
        let (inp, out, n) = (7, 5, 9);
        let (w, b) = torch_layer(inp, out, 0);
        let x: Vec<f32> = (0..n * inp)
            .map(|k| ((k * 13 % 17) as f32 - 8.0) / 5.0)
            .collect();
        let lin = Linear::from_torch(&w, Some(&b), inp, out);
        let mut y = vec![f32::NAN; n * out];
        lin.forward(&x, n, &mut y);
        for (a, want) in y.iter().zip(plain(&w, &b, &x, inp, out)) {
            assert!((a - want).abs() < 1e-5, "{a} vs {want}");
        }
    }

    /// [[A, B], [None, C]] over [x0 | x1] is [x0 A^T + x1 B^T + bA + bB | x1 C^T + bC].
    #[test]
    fn blocks_are_the_sum_of_their_layers() {
        let (i0, i1, o0, o1, n) = (3, 4, 5, 6, 7);
        let (wa, ba) = torch_layer(i0, o0, 1);
        let (wb, bb) = torch_layer(i1, o0, 2);
        let (wc, bc) = torch_layer(i1, o1, 3);
        let (a, b, c) = (
            Linear::from_torch(&wa, Some(&ba), i0, o0),
            Linear::from_torch(&wb, Some(&bb), i1, o0),
            Linear::from_torch(&wc, Some(&bc), i1, o1),
        );
        let fused = Linear::blocks(&[&[Some(&a), Some(&b)], &[None, Some(&c)]]);
        assert_eq!((fused.inp, fused.out), (i0 + i1, o0 + o1));
        let x0: Vec<f32> = (0..n * i0).map(|k| (k % 5) as f32 - 2.0).collect();
        let x1: Vec<f32> = (0..n * i1).map(|k| (k % 7) as f32 * 0.5 - 1.0).collect();
        let mut x = vec![];
        for r in 0..n {
            x.extend_from_slice(&x0[r * i0..(r + 1) * i0]);
            x.extend_from_slice(&x1[r * i1..(r + 1) * i1]);
        }
        let mut y = vec![0.0; n * (o0 + o1)];
        fused.forward(&x, n, &mut y);
        let (ya, yb, yc) = (
            plain(&wa, &ba, &x0, i0, o0),
            plain(&wb, &bb, &x1, i1, o0),
            plain(&wc, &bc, &x1, i1, o1),
        );
        for r in 0..n {
            for o in 0..o0 {
                let want = ya[r * o0 + o] + yb[r * o0 + o];
                assert!((y[r * (o0 + o1) + o] - want).abs() < 1e-4);
            }
            for o in 0..o1 {
                assert!((y[r * (o0 + o1) + o0 + o] - yc[r * o1 + o]).abs() < 1e-4);
            }
        }
    }

    #[test]
    fn fast_exp_sigmoid_tanh_match_std() {
        let mut worst = (0.0f32, 0.0f32, 0.0f32);
        for k in -20000..=20000 {
            let x = k as f32 * 0.004; // -80..80
            let rel = (exp(x) - x.exp()).abs() / x.exp();
            worst.0 = worst.0.max(rel);
            worst.1 = worst.1.max((sigmoid(x) - 1.0 / (1.0 + (-x).exp())).abs());
            worst.2 = worst.2.max((tanh(x) - x.tanh()).abs());
        }
        assert!(worst.0 < 1e-6, "exp rel error {}", worst.0);
        assert!(worst.1 < 1e-6 && worst.2 < 1e-6, "{worst:?}");
        assert_eq!(tanh(200.0), 1.0);
        assert_eq!(tanh(-200.0), -1.0);
        assert!(exp(-1000.0) >= 0.0 && exp(-1000.0) < 1e-37);
    }

    #[test]
    fn softmax_is_stable_and_normalized() {
        let mut p = [0.0; 5];
        softmax(&[1000.0, 999.0, -1e30, 0.0, 1000.0], &mut p);
        assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        assert!(p.iter().all(|v| v.is_finite()));
        assert!((p[0] - p[4]).abs() < 1e-7 && p[0] > p[1] && p[2] == 0.0);
    }

    #[test]
    fn weight_files_fail_with_the_file_named() {
        let err = Weights::from_bytes(b"\x08\x00\x00\x00\x00\x00\x00\x00{\"a\":1}", "w.st")
            .unwrap_err()
            .to_string();
        assert!(err.contains("w.st"), "{err}");
        let err = Weights::read("/nonexistent/dir/w.safetensors")
            .unwrap_err()
            .to_string();
        assert!(err.contains("/nonexistent/dir/w.safetensors"), "{err}");
    }
}
