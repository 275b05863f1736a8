//! The PIBT shield (issue 15, core part; CS-PIBT, Veerapaneni et al., ICAPS 2024): a
//! policy's p_i order each agent's PIBT candidates, PIBT's priority inheritance and
//! priorities decide who yields, so the joint move is collision-free by construction
//! while following the policy where it can. Candidates are sorted by p_i, or sampled
//! without replacement in proportion to p_i (an exponential race); moves of
//! probability 0 come last, nearer to the goal first.

use crate::dist::DistTable;
use crate::expert::{sort_by_key, CandidateOrder};
use crate::grid::{Cell, Grid, NUM_ACTIONS};
use crate::rng::Rng;

/// Candidate order from p_i (5 floats per agent, action order).
pub struct ProbOrder<'a> {
    pub grid: &'a Grid,
    pub dist: &'a DistTable,
    pub probs: &'a [f32],
    /// Sample without replacement from this stream; `None`: sort by p_i.
    pub rng: Option<&'a mut Rng>,
}

impl CandidateOrder for ProbOrder<'_> {
    fn order(&mut self, i: usize, from: Cell, out: &mut [Cell; NUM_ACTIONS]) -> usize {
        let mut key = [0u64; NUM_ACTIONS];
        let mut len = 0;
        for a in 0..NUM_ACTIONS {
            let Some(v) = self.grid.step(from, a) else {
                continue;
            };
            let p = self.probs[i * NUM_ACTIONS + a].max(0.0) as f64;
            // Smaller key first. Positive p: 1 - p (sorted) or Exp(1) / p (sampled; the
            // order of an exponential race is sampling without replacement); then the
            // distance to the goal.
            let primary: u64 = if p > 0.0 {
                let k = match self.rng.as_deref_mut() {
                    None => 1.0 - p,
                    Some(r) => -(1.0 - r.next_f64()).ln() / p,
                };
                (k.clamp(0.0, 4e6) * 1e6) as u64
            } else {
                (1 << 43) - 1
            };
            let d = (self.dist.dist(i, v) as u64).min((1 << 20) - 1);
            key[len] = (primary << 20) | d;
            out[len] = v;
            len += 1;
        }
        sort_by_key(out, &mut key, len);
        len
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::expert::{action_between, Pibt};
    use crate::grid::NONE;
    use crate::instance::random_agents;
    use crate::lacam::{Budget, Lacam, Status};
    use crate::mapgen::{random_grid, Placement};
    use crate::metrics::validate_solution;

    fn roll(
        g: &Grid,
        starts: &[Cell],
        goals: &[Cell],
        probs_of: &mut dyn FnMut(&[Cell], &mut [f32]),
        sample: bool,
        limit: usize,
    ) -> Vec<Vec<Cell>> {
        let mut d = DistTable::default();
        d.rebuild(g, goals);
        let mut pibt = Pibt::default();
        let mut rng = Rng::from_keys(&[7]);
        let mut pos = starts.to_vec();
        let mut path = vec![pos.clone()];
        let mut act = vec![0u8; pos.len()];
        let mut probs = vec![0f32; pos.len() * NUM_ACTIONS];
        for _ in 0..limit {
            if pos == goals {
                break;
            }
            let mut occ = vec![NONE; g.cells()];
            for (i, &c) in pos.iter().enumerate() {
                occ[c as usize] = i as u32;
            }
            probs_of(&pos, &mut probs);
            let mut order = ProbOrder {
                grid: g,
                dist: &d,
                probs: &probs,
                rng: sample.then_some(&mut rng),
            };
            pibt.plan_with(g, &pos, goals, &occ, &d, &mut order, &mut act);
            for i in 0..pos.len() {
                pos[i] = g.step(pos[i], act[i] as usize).unwrap();
            }
            path.push(pos.clone());
        }
        path
    }

    #[test]
    fn the_shield_never_collides_whatever_the_policy_says() {
        let mut rng = Rng::from_keys(&[11]);
        for k in 0..20 {
            let g = random_grid(10, 10, 0.2, Placement::Exact, &mut rng).unwrap();
            let (starts, goals) = random_agents(&g, 25, &mut rng).unwrap();
            let mut noise = Rng::from_keys(&[k]);
            let mut random_policy = |_: &[Cell], p: &mut [f32]| {
                for x in p.iter_mut() {
                    *x = noise.next_f32();
                }
            };
            let path = roll(&g, &starts, &goals, &mut random_policy, k % 2 == 0, 60);
            validate_solution(&g, &starts, None, &path).unwrap();
        }
    }

    #[test]
    fn two_agents_on_each_others_goals_pass_when_the_policy_points_the_way() {
        // The policy only ever says "stay": pure DPCN stands still forever here; the
        // shield's priority inheritance still pushes one agent into the pocket.
        let g = Grid::from_ascii("@@.@@\n.....\n").unwrap();
        let starts = [g.cell(1, 1), g.cell(1, 2)];
        let goals = [g.cell(1, 2), g.cell(1, 1)];
        let mut stay = |_: &[Cell], p: &mut [f32]| {
            for (k, x) in p.iter_mut().enumerate() {
                *x = if k % NUM_ACTIONS == 0 { 1.0 } else { 0.0 };
            }
        };
        let path = roll(&g, &starts, &goals, &mut stay, false, 50);
        validate_solution(&g, &starts, None, &path).unwrap();
        // Stay is ranked first, so the agents only move when pushed: they stay.
        assert_eq!(path.last().unwrap().as_slice(), &starts);
        // A policy that prefers the goal direction: solved through the pocket.
        let d = {
            let mut d = DistTable::default();
            d.rebuild(&g, &goals);
            d
        };
        let mut toward = |pos: &[Cell], p: &mut [f32]| {
            for (i, &c) in pos.iter().enumerate() {
                for a in 0..NUM_ACTIONS {
                    let closer = g.step(c, a).is_some_and(|v| d.dist(i, v) < d.dist(i, c));
                    p[i * NUM_ACTIONS + a] = if closer { 0.9 } else { 0.025 };
                }
            }
        };
        let path = roll(&g, &starts, &goals, &mut toward, false, 50);
        validate_solution(&g, &starts, None, &path).unwrap();
        // The LaCAM shield: the same preferences rank the generator's candidates inside
        // LaCAM, which is complete, so the swap through the pocket is found.
        let mut probs = vec![0f32; 2 * NUM_ACTIONS];
        toward(&starts, &mut probs);
        let mut rank = |_depth: u32, i: usize, from: Cell, cells: &mut [Cell]| {
            cells.sort_by(|&a, &b| {
                let pa = probs[i * NUM_ACTIONS + action_between(&g, from, a) as usize];
                let pb = probs[i * NUM_ACTIONS + action_between(&g, from, b) as usize];
                pb.total_cmp(&pa)
            });
        };
        let mut l = Lacam::default();
        let out = l.solve_with(
            &g,
            &d,
            &starts,
            &goals,
            &mut Rng::from_keys(&[1]),
            Budget::default(),
            &mut rank,
        );
        assert_eq!(out.status, Status::Solved);
        validate_solution(&g, &starts, Some(&goals), &l.plan_paths()).unwrap();
    }
}
