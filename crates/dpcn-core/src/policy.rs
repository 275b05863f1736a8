//! Intentions from action distributions, and the built-in `greedy` policy that
//! stands in for the intention network in headless rollouts and baselines.

use crate::dist::DistTable;
use crate::error::{Error, Result};
use crate::grid::{Cell, NUM_ACTIONS};
use crate::rng::Rng;

/// Default share of uniformly random actions in the greedy policy.
pub const DEFAULT_GREEDY_EPS: f32 = 0.05;

/// Greedy p_i: uniform over the actions whose heuristic channel is 1 at the agent's
/// cell (stay when on goal or when no move helps), mixed with `eps` of uniform.
pub fn greedy_probs(pos: &[Cell], goals: &[Cell], dist: &DistTable, eps: f32, out: &mut [f32]) {
    let base = eps / NUM_ACTIONS as f32;
    for i in 0..pos.len() {
        let p = &mut out[i * NUM_ACTIONS..(i + 1) * NUM_ACTIONS];
        p.fill(base);
        let bits = if pos[i] == goals[i] {
            0
        } else {
            dist.bits(i, pos[i])
        };
        let good = bits.count_ones();
        if good == 0 {
            p[0] += 1.0 - eps;
        } else {
            let share = (1.0 - eps) / good as f32;
            for a in 0..4 {
                if bits & (1 << a) != 0 {
                    p[a + 1] += share;
                }
            }
        }
    }
}

/// Check one agent's distribution: finite, non-negative, positive mass.
/// `offset` is the agent's index in the caller's (flattened) buffer, for the message.
pub fn check_probs(p: &[f32], offset: usize) -> Result<f32> {
    let mut sum = 0.0f32;
    for (a, &x) in p.iter().enumerate() {
        if !x.is_finite() || x < 0.0 {
            return Err(Error::value(
                "probs",
                offset,
                format!("action {a} has probability {x}; probabilities must be finite and >= 0"),
            ));
        }
        sum += x;
    }
    if sum <= 0.0 {
        return Err(Error::value(
            "probs",
            offset,
            "all probabilities are 0; an agent needs positive mass",
        ));
    }
    if !sum.is_finite() {
        // Sampling against an infinite sum always picks the last positive action.
        return Err(Error::value(
            "probs",
            offset,
            format!("the probabilities sum to {sum} in float32; scale them to sum to about 1"),
        ));
    }
    Ok(sum)
}

/// Choose each agent's intention from p_i: sampled (seeded) or argmax (first maximum).
/// `first_agent` is the flattened index of agent 0, used in error messages.
pub fn choose_intentions(
    probs: &[f32],
    sample: bool,
    rng: &mut Rng,
    first_agent: usize,
    out: &mut [u8],
) -> Result<()> {
    for (i, slot) in out.iter_mut().enumerate() {
        let p: &[f32; NUM_ACTIONS] = probs[i * NUM_ACTIONS..(i + 1) * NUM_ACTIONS]
            .try_into()
            .unwrap();
        // Fast check without an early return per action: `0 <= x <= MAX` is false for NaN,
        // negatives and infinities. The sum is the one `check_probs` computes (same
        // order; starting from 0.0 only changes the sign of a zero sum, an error either
        // way); on any doubt the full check runs and names the problem.
        let ok = p
            .iter()
            .fold(true, |ok, &x| ok & (0.0..=f32::MAX).contains(&x));
        let sum = p[1..].iter().fold(p[0], |s, &x| s + x);
        let sum = if ok && sum > 0.0 && sum <= f32::MAX {
            sum
        } else {
            check_probs(p, first_agent + i)?
        };
        let mut chosen = 0;
        if sample {
            let u = rng.next_f32() * sum;
            let mut acc = 0.0;
            for (a, &x) in p.iter().enumerate() {
                if x > 0.0 {
                    acc += x;
                    chosen = a;
                    if u < acc {
                        break;
                    }
                }
            }
        } else {
            for a in 1..NUM_ACTIONS {
                if p[a] > p[chosen] {
                    chosen = a;
                }
            }
        }
        *slot = chosen as u8;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;

    #[test]
    fn overflowing_sums_are_refused() {
        let mut rng = Rng::from_keys(&[1]);
        let mut out = [0u8; 1];
        let e = choose_intentions(&[3e38; 5], true, &mut rng, 7, &mut out).unwrap_err();
        assert!(e.to_string().contains("`probs`[7]"), "{e}");
        assert!(e.to_string().contains("sum to inf"), "{e}");
    }

    #[test]
    fn greedy_prefers_shortest_moves_and_stays_on_goal() {
        let g = Grid::from_ascii("...\n...\n").unwrap();
        let pos = [g.cell(0, 0), g.cell(1, 2)];
        let goals = [g.cell(1, 1), g.cell(1, 2)];
        let mut d = DistTable::default();
        d.rebuild(&g, &goals);
        let mut p = vec![0.0; 10];
        greedy_probs(&pos, &goals, &d, 0.0, &mut p);
        assert_eq!(&p[..5], &[0.0, 0.0, 0.5, 0.0, 0.5]);
        assert_eq!(&p[5..], &[1.0, 0.0, 0.0, 0.0, 0.0]);
        greedy_probs(&pos, &goals, &d, 0.05, &mut p);
        assert!((p[..5].iter().sum::<f32>() - 1.0).abs() < 1e-6);
        assert!(p[0] > 0.0);
    }

    #[test]
    fn nan_and_zero_mass_are_errors_naming_the_agent() {
        let mut r = Rng::from_keys(&[0]);
        let mut out = [0u8; 2];
        let probs = [0.2, 0.2, 0.2, 0.2, 0.2, 0.1, f32::NAN, 0.0, 0.0, 0.0];
        let e = choose_intentions(&probs, true, &mut r, 10, &mut out).unwrap_err();
        assert!(e.to_string().contains("`probs`[11]"), "{e}");
        let zero = [0.0; 5];
        let e = choose_intentions(&zero, false, &mut r, 0, &mut out[..1]).unwrap_err();
        assert!(e.to_string().contains("positive mass"), "{e}");
    }

    #[test]
    fn argmax_and_sampling() {
        let mut r = Rng::from_keys(&[3]);
        let probs = [0.1, 0.0, 0.7, 0.2, 0.0];
        let mut out = [9u8];
        choose_intentions(&probs, false, &mut r, 0, &mut out).unwrap();
        assert_eq!(out[0], 2);
        let mut counts = [0; 5];
        for _ in 0..5000 {
            choose_intentions(&probs, true, &mut r, 0, &mut out).unwrap();
            counts[out[0] as usize] += 1;
        }
        assert_eq!(counts[1], 0);
        assert_eq!(counts[4], 0);
        assert!(counts[2] > 3300 && counts[2] < 3700, "{counts:?}");
    }
}
