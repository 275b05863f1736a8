//! Native inference of the two learned parts of DPCN (issue 14): the intention network
//! f^P (appendix A) and PNSE (appendix B), read from `.safetensors` files that
//! `dpcn export-weights` writes from the PyTorch checkpoints.
//!
//! The networks are small (194k and 17k parameters), so at the batch sizes of a MAPF
//! step (tens to hundreds of agents per env) the cost is per-call overhead, not
//! arithmetic: running them here, on the same threads as the world and without a round
//! trip to Python per negotiation round, is what makes the full planner fast. Dense
//! layers go through `matrixmultiply`'s sgemm (the only kernel that matters at these
//! sizes); everything else is plain loops over rows.
//!
//! Layout mirrors `python/dpcn/nets/{intention,pnse}.py` exactly, weight names included,
//! and parity with torch is tested from Python (`tests/test_native.py`).

pub mod intention;
pub mod planner;
pub mod pnse;
pub mod weights;

pub use intention::{IntentionConfig, IntentionNet, IntentionState};
pub use planner::NativePlanner;
pub use pnse::{Pnse, PnseConfig, MEMBER_FEATURES};
pub use weights::Weights;

/// A dense layer y = x W^T + b, W stored row-major [out, in] as torch does.
#[derive(Debug, Clone)]
pub struct Linear {
    pub w: Vec<f32>,
    pub b: Option<Vec<f32>>,
    pub inp: usize,
    pub out: usize,
}

impl Linear {
    /// `x` [n, inp] row-major into `y` [n, out]; `y` is overwritten.
    pub fn forward(&self, x: &[f32], n: usize, y: &mut [f32]) {
        debug_assert_eq!(x.len(), n * self.inp);
        debug_assert_eq!(y.len(), n * self.out);
        if n == 0 {
            return;
        }
        match &self.b {
            Some(b) => {
                for row in y.chunks_exact_mut(self.out) {
                    row.copy_from_slice(b);
                }
            }
            None => y.fill(0.0),
        }
        self.forward_add(x, n, y);
    }

    /// `y += x W^T` (no bias), for sums of several layers' outputs.
    pub fn forward_add(&self, x: &[f32], n: usize, y: &mut [f32]) {
        if n == 0 {
            return;
        }
        // SAFETY: the slices hold n x inp, out x inp and n x out floats (checked above
        // by the callers' buffer sizes), and the strides below describe exactly those
        // row-major layouts (W^T read through column strides).
        unsafe {
            matrixmultiply::sgemm(
                n,
                self.inp,
                self.out,
                1.0,
                x.as_ptr(),
                self.inp as isize,
                1,
                self.w.as_ptr(),
                1,
                self.inp as isize,
                1.0,
                y.as_mut_ptr(),
                self.out as isize,
                1,
            );
        }
    }

    pub fn bias_add(&self, y: &mut [f32]) {
        if let Some(b) = &self.b {
            for row in y.chunks_exact_mut(self.out) {
                for (v, bb) in row.iter_mut().zip(b) {
                    *v += bb;
                }
            }
        }
    }
}

pub(crate) fn relu(x: &mut [f32]) {
    for v in x {
        *v = v.max(0.0);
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

    #[test]
    fn linear_matches_a_plain_loop() {
        let (inp, out, n) = (7, 5, 9);
        let w: Vec<f32> = (0..inp * out)
            .map(|k| ((k * 37 % 11) as f32 - 5.0) / 7.0)
            .collect();
        let b: Vec<f32> = (0..out).map(|k| k as f32 * 0.25 - 0.5).collect();
        let x: Vec<f32> = (0..n * inp)
            .map(|k| ((k * 13 % 17) as f32 - 8.0) / 5.0)
            .collect();
        let lin = Linear {
            w: w.clone(),
            b: Some(b.clone()),
            inp,
            out,
        };
        let mut y = vec![f32::NAN; n * out];
        lin.forward(&x, n, &mut y);
        for i in 0..n {
            for o in 0..out {
                let want: f32 = b[o]
                    + (0..inp)
                        .map(|k| x[i * inp + k] * w[o * inp + k])
                        .sum::<f32>();
                assert!((y[i * out + o] - want).abs() < 1e-5, "row {i} col {o}");
            }
        }
        // forward_add accumulates, bias_add adds the bias once more
        lin.forward_add(&x, n, &mut y);
        lin.bias_add(&mut y);
        for i in 0..n {
            for o in 0..out {
                let once: f32 = b[o]
                    + (0..inp)
                        .map(|k| x[i * inp + k] * w[o * inp + k])
                        .sum::<f32>();
                assert!((y[i * out + o] - 2.0 * once).abs() < 1e-4);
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
