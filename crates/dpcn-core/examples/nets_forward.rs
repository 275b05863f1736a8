//! The intention network's forward pass alone, one env of N agents on this thread:
//! best-of-K wall time per call (the minimum is what survives a shared machine).
//!
//!     cargo run --release -p dpcn-core --example nets_forward -- WEIGHTS.safetensors [N] [K]

use dpcn_core::nets::{IntentionNet, IntentionScratch};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .ok_or("usage: nets_forward WEIGHTS.safetensors [N] [K]")?;
    let n: usize = args.get(2).map_or(Ok(256), |s| s.parse())?;
    let k: usize = args.get(3).map_or(Ok(200), |s| s.parse())?;
    let net = IntentionNet::read(path)?;
    let cfg = net.cfg.clone();
    let val = |i: usize| ((i * 2654435761) % 1000) as f32 / 1000.0 - 0.5;
    let obs: Vec<f32> = (0..n * net.obs_len())
        .map(|i| (val(i) > 0.2) as u8 as f32)
        .collect();
    let vec: Vec<f32> = (0..n * cfg.vec_len).map(val).collect();
    let (mut h, mut c) = (vec![0.0; n * cfg.lstm], vec![0.0; n * cfg.lstm]);
    let mut msg = vec![0.0; n * cfg.msg_dim];
    let (mut logits, mut hidden) = (vec![0.0; n * 5], vec![0.0; n * cfg.lstm]);
    let mut s = IntentionScratch::default();
    let mut best = f64::INFINITY;
    for _ in 0..k {
        let t = Instant::now();
        net.forward(
            &mut s,
            n,
            &obs,
            &vec,
            &mut h,
            &mut c,
            &mut msg,
            &mut logits,
            &mut hidden,
            None,
        );
        best = best.min(t.elapsed().as_secs_f64());
    }
    println!(
        "n={n} isa={:?} best {:.3} ms, checksum {:.6}",
        dpcn_core::nets::gemm::isa(),
        best * 1e3,
        logits.iter().sum::<f32>()
    );
    Ok(())
}
