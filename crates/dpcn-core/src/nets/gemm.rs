//! The one matrix kernel of the networks: Y (op)= X W^T + b with W^T laid out once at
//! load ([inp, out], columns padded to a multiple of [`LANES`]), register-tiled, and
//! compiled per instruction set (AVX-512, AVX2+FMA, portable) behind one runtime check.
//!
//! Why not a BLAS: at these sizes (k = 11..256, out = 5..256, tens to hundreds of rows)
//! a general sgemm spends as much time packing both operands on every call as in its
//! kernel (perf: `matrixmultiply`'s packing was a third of its time). Here the weights
//! are packed once, the activations are read in place (any row stride, so concatenated
//! inputs and outputs are column ranges of one buffer, never copies), and bias, ReLU and
//! residual adds happen in the store.
//!
//! Every output element is a sum over k in the same order (0, 1, ..., k-1) whatever the
//! tile shape, so the AVX-512 and AVX2 paths give bit-identical results; the portable
//! path differs by FMA rounding only. Nothing depends on the thread count.

/// Column granularity of the packed weights (one AVX-512 register of f32).
pub const LANES: usize = 16;

/// Which compiled variant runs (detected once; `DPCN_NATIVE_ISA=avx2|portable` forces a
/// lower one, for comparing the paths).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    Avx512,
    Avx2,
    Portable,
}

pub fn isa() -> Isa {
    static ISA: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
    *ISA.get_or_init(|| {
        let best = detect();
        match std::env::var("DPCN_NATIVE_ISA").as_deref() {
            Ok("portable") => Isa::Portable,
            Ok("avx2") if best != Isa::Portable => Isa::Avx2,
            _ => best,
        }
    })
}

#[cfg(target_arch = "x86_64")]
fn detect() -> Isa {
    if is_x86_feature_detected!("avx512f")
        && is_x86_feature_detected!("avx512vl")
        && is_x86_feature_detected!("fma")
    {
        Isa::Avx512
    } else if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
        Isa::Avx2
    } else {
        Isa::Portable
    }
}

#[cfg(not(target_arch = "x86_64"))]
fn detect() -> Isa {
    Isa::Portable
}

pub fn round_up(n: usize) -> usize {
    n.div_ceil(LANES) * LANES
}

/// What the store does with a tile's sums `acc` (bias `b` is padded, zeros if none).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Store {
    /// y = acc + b
    Set,
    /// y = max(acc + b, 0)
    SetRelu,
    /// y = y + (acc + b)
    Add,
    /// y = max(y + (acc + b), 0)
    AddRelu,
}

/// Operands of one product, all row-major with explicit row strides (in floats).
/// `wt` is W^T [k, ldw]; columns `0..cols_pad` of it are read (cols_pad a multiple of
/// LANES, <= ldw) and columns `0..cols` of y written.
#[derive(Debug, Clone, Copy)]
pub struct Gemm<'a> {
    pub rows: usize,
    pub k: usize,
    pub cols: usize,
    pub cols_pad: usize,
    pub x: &'a [f32],
    pub ldx: usize,
    pub wt: &'a [f32],
    pub ldw: usize,
    /// [cols_pad] or empty (no bias)
    pub b: &'a [f32],
    pub ldy: usize,
    pub store: Store,
}

impl Gemm<'_> {
    /// Panics (a bug in the caller, never input-dependent) unless every access is in
    /// bounds; the kernel below then reads and writes without checks.
    fn check(&self, y: &[f32]) {
        let g = self;
        assert!(g.cols_pad.is_multiple_of(LANES) && g.cols <= g.cols_pad && g.cols_pad <= g.ldw);
        assert!(g.b.is_empty() || g.b.len() >= g.cols_pad);
        if g.rows > 0 {
            assert!(g.k <= g.ldx && g.x.len() >= (g.rows - 1) * g.ldx + g.k);
            assert!(g.cols <= g.ldy && y.len() >= (g.rows - 1) * g.ldy + g.cols);
        }
        if g.k > 0 {
            assert!(g.wt.len() >= (g.k - 1) * g.ldw + g.cols_pad);
        }
    }
}

/// Runs `g` into `y` with the best compiled variant (per call: for the small products
/// outside the intention network's fused forward).
pub fn gemm(g: &Gemm, y: &mut [f32]) {
    match isa() {
        // SAFETY: isa() returned these only where the CPU has the features.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => unsafe { gemm_avx512(g, y) },
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { gemm_avx2(g, y) },
        _ => gemm_with::<false, false>(g, y),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
unsafe fn gemm_avx512(g: &Gemm, y: &mut [f32]) {
    gemm_with::<true, true>(g, y)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn gemm_avx2(g: &Gemm, y: &mut [f32]) {
    gemm_with::<false, true>(g, y)
}

/// The kernel, inlined into each caller's instruction set: `WIDE` picks 64-column
/// tiles (32 vector registers of AVX-512) over 16-column ones, `FMA` fused multiply-add.
#[inline(always)]
pub fn gemm_with<const WIDE: bool, const FMA: bool>(g: &Gemm, y: &mut [f32]) {
    g.check(y);
    if g.rows == 0 {
        return;
    }
    let mut c0 = 0;
    if WIDE {
        while c0 + 64 <= g.cols_pad {
            // SAFETY: bounds checked by g.check for every column below cols_pad
            unsafe { cols_tile::<4, 64, FMA>(g, c0, y) };
            c0 += 64;
        }
    }
    while c0 < g.cols_pad {
        // SAFETY: as above
        unsafe { cols_tile::<4, 16, FMA>(g, c0, y) };
        c0 += 16;
    }
}

/// Columns c0..c0+C of every row: tiles of R rows, then single rows.
#[inline(always)]
unsafe fn cols_tile<const R: usize, const C: usize, const FMA: bool>(
    g: &Gemm,
    c0: usize,
    y: &mut [f32],
) {
    let mut i = 0;
    while i + R <= g.rows {
        let acc = tile::<R, C, FMA>(g, i, c0);
        store::<R, C>(g, i, c0, &acc, y);
        i += R;
    }
    while i < g.rows {
        let acc = tile::<1, C, FMA>(g, i, c0);
        store::<1, C>(g, i, c0, &acc, y);
        i += 1;
    }
}

#[inline(always)]
unsafe fn tile<const R: usize, const C: usize, const FMA: bool>(
    g: &Gemm,
    i: usize,
    c0: usize,
) -> [[f32; C]; R] {
    let mut acc = [[0.0f32; C]; R];
    let x = g.x.as_ptr().add(i * g.ldx);
    let w = g.wt.as_ptr().add(c0);
    for p in 0..g.k {
        let wp = w.add(p * g.ldw);
        let mut wv = [0.0f32; C];
        for c in 0..C {
            wv[c] = *wp.add(c);
        }
        for (r, row) in acc.iter_mut().enumerate() {
            let xv = *x.add(r * g.ldx + p);
            for c in 0..C {
                row[c] = if FMA {
                    xv.mul_add(wv[c], row[c])
                } else {
                    row[c] + xv * wv[c]
                };
            }
        }
    }
    acc
}

#[inline(always)]
unsafe fn store<const R: usize, const C: usize>(
    g: &Gemm,
    i: usize,
    c0: usize,
    acc: &[[f32; C]; R],
    y: &mut [f32],
) {
    let width = C.min(g.cols.saturating_sub(c0));
    if width == 0 {
        return;
    }
    let zeros = [0.0f32; C];
    let b: &[f32] = if g.b.is_empty() {
        &zeros
    } else {
        std::slice::from_raw_parts(g.b.as_ptr().add(c0), C)
    };
    for (r, a) in acc.iter().enumerate() {
        let yr = std::slice::from_raw_parts_mut(y.as_mut_ptr().add((i + r) * g.ldy + c0), width);
        match g.store {
            Store::Set => {
                for c in 0..width {
                    yr[c] = a[c] + b[c];
                }
            }
            Store::SetRelu => {
                for c in 0..width {
                    yr[c] = relu1(a[c] + b[c]);
                }
            }
            Store::Add => {
                for c in 0..width {
                    yr[c] += a[c] + b[c];
                }
            }
            Store::AddRelu => {
                for c in 0..width {
                    yr[c] = relu1(yr[c] + (a[c] + b[c]));
                }
            }
        }
    }
}

/// max(x, 0) in the form that compiles to one vector max (f32::max's NaN rules don't).
#[inline(always)]
pub(crate) fn relu1(x: f32) -> f32 {
    if x > 0.0 {
        x
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn val(k: usize, m: usize) -> f32 {
        ((k * 37 + m * 11) % 23) as f32 / 7.0 - 1.5
    }

    /// Every variant this CPU runs, every store, odd sizes and strides: equal to a
    /// plain f64 loop.
    #[test]
    fn every_variant_matches_a_plain_loop() {
        for &(rows, k, cols, ldx_extra, ldy_extra) in &[
            (1, 1, 1, 0, 0),
            (7, 13, 5, 3, 2),
            (9, 72, 128, 0, 32),
            (5, 16, 70, 48, 1),
            (258, 64, 37, 0, 0),
        ] {
            let cols_pad = round_up(cols);
            let ldw = cols_pad + 16;
            let (ldx, ldy) = (k + ldx_extra, cols + ldy_extra);
            let x: Vec<f32> = (0..rows * ldx).map(|i| val(i, 1)).collect();
            let wt: Vec<f32> = (0..k * ldw).map(|i| val(i, 2)).collect();
            let b: Vec<f32> = (0..cols_pad).map(|i| val(i, 3)).collect();
            for store in [Store::Set, Store::SetRelu, Store::Add, Store::AddRelu] {
                for bias in [true, false] {
                    let g = Gemm {
                        rows,
                        k,
                        cols,
                        cols_pad,
                        x: &x,
                        ldx,
                        wt: &wt,
                        ldw,
                        b: if bias { &b } else { &[] },
                        ldy,
                        store,
                    };
                    let y0: Vec<f32> = (0..rows * ldy).map(|i| val(i, 4)).collect();
                    let mut want = y0.clone();
                    for r in 0..rows {
                        for c in 0..cols {
                            let mut s: f64 = (0..k)
                                .map(|p| x[r * ldx + p] as f64 * wt[p * ldw + c] as f64)
                                .sum();
                            if bias {
                                s += b[c] as f64;
                            }
                            if matches!(store, Store::Add | Store::AddRelu) {
                                s += y0[r * ldy + c] as f64;
                            }
                            if matches!(store, Store::SetRelu | Store::AddRelu) {
                                s = s.max(0.0);
                            }
                            want[r * ldy + c] = s as f32;
                        }
                    }
                    let mut outs = vec![];
                    let mut y = y0.clone();
                    gemm_with::<false, false>(&g, &mut y);
                    outs.push(("portable", y));
                    #[cfg(target_arch = "x86_64")]
                    if detect() != Isa::Portable {
                        let mut y = y0.clone();
                        unsafe { gemm_avx2(&g, &mut y) };
                        outs.push(("avx2", y));
                    }
                    #[cfg(target_arch = "x86_64")]
                    if detect() == Isa::Avx512 {
                        let mut y = y0.clone();
                        unsafe { gemm_avx512(&g, &mut y) };
                        outs.push(("avx512", y));
                    }
                    for (name, y) in &outs {
                        for (j, (a, w)) in y.iter().zip(&want).enumerate() {
                            assert!(
                                (a - w).abs() <= 1e-4 * (1.0 + w.abs()),
                                "{name} {rows}x{k}x{cols} {store:?} bias={bias} [{j}]: {a} vs {w}"
                            );
                        }
                    }
                    // tile shapes never change the order of the sums
                    if outs.len() == 3 {
                        assert_eq!(outs[1].1, outs[2].1, "avx2 and avx512 differ");
                    }
                }
            }
        }
    }
}
