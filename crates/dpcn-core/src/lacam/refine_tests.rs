//! LaCAM*'s refinement of the sum of costs: against a brute-force optimum on tiny
//! instances, with iterative refinement beside it, and the ranking under a step limit.

use super::*;
use crate::grid::NUM_ACTIONS;
use crate::instance::random_agents;
use crate::mapgen::{random_grid, Placement};
use crate::metrics::validate_solution;

/// Sum of costs of a plan (one configuration per timestep), as lacam3 counts it: each
/// agent's first timestep from which it stays on its goal.
fn plan_soc(plan: &[Vec<Cell>], goals: &[Cell]) -> u32 {
    (0..goals.len())
        .map(|i| {
            (0..plan.len())
                .rev()
                .find(|&t| plan[t][i] != goals[i])
                .map_or(0, |t| t as u32 + 1)
        })
        .sum()
}

/// Every joint move from `q` (staying included) with no vertex or swap collision,
/// agents in `fixed` staying where they are.
fn joint_moves(g: &Grid, q: &[Cell], fixed: u32) -> Vec<Vec<Cell>> {
    fn go(g: &Grid, q: &[Cell], fixed: u32, next: &mut Vec<Cell>, out: &mut Vec<Vec<Cell>>) {
        let i = next.len();
        if i == q.len() {
            out.push(next.clone());
            return;
        }
        let mut cells = vec![q[i]];
        if fixed & (1 << i) == 0 {
            cells.extend((0..NUM_ACTIONS).filter_map(|a| g.step(q[i], a)));
        }
        cells.dedup();
        for v in cells {
            let clash = (0..i).any(|j| next[j] == v || (next[j] == q[i] && q[j] == v));
            if !clash {
                next.push(v);
                go(g, q, fixed, next, out);
                next.pop();
            }
        }
    }
    let mut out = vec![];
    go(g, q, fixed, &mut Vec::new(), &mut out);
    out
}

/// The optimal sum of costs by Dijkstra over (configuration, agents that have stopped
/// on their goals for good): a step costs one per agent not yet stopped, and an agent
/// on its goal may stop at no cost. For a handful of agents on a few cells.
fn brute_force_soc(g: &Grid, starts: &[Cell], goals: &[Cell]) -> u32 {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let n = starts.len();
    let all = (1u32 << n) - 1;
    let mut best: HashMap<(Vec<Cell>, u32), u32> = HashMap::new();
    let mut heap = BinaryHeap::new();
    heap.push(Reverse((0u32, starts.to_vec(), 0u32)));
    while let Some(Reverse((c, q, done))) = heap.pop() {
        if done == all {
            return c;
        }
        if best.get(&(q.clone(), done)).is_some_and(|&b| b < c) {
            continue;
        }
        let mut next: Vec<(u32, Vec<Cell>, u32)> = vec![];
        for i in 0..n {
            if done & (1 << i) == 0 && q[i] == goals[i] {
                next.push((c, q.clone(), done | (1 << i)));
            }
        }
        let pay = n as u32 - done.count_ones();
        for m in joint_moves(g, &q, done) {
            next.push((c + pay, m, done));
        }
        for (c2, q2, d2) in next {
            let key = (q2.clone(), d2);
            if best.get(&key).is_none_or(|&b| c2 < b) {
                best.insert(key, c2);
                heap.push(Reverse((c2, q2, d2)));
            }
        }
    }
    panic!("unsolvable")
}

#[test]
fn brute_force_soc_knows_a_swap_in_a_corridor_with_a_pocket() {
    // Two agents exchange the ends of a 3-cell corridor with a pocket above its middle:
    // one walks into the pocket (2 steps) and out to its goal (2 more) while the other
    // follows it in and passes below (3 steps): 4 + 3 = 7; the lower bound 4 is not
    // reachable.
    let g = Grid::from_ascii("@.@\n...\n").unwrap();
    let starts = [g.cell(1, 0), g.cell(1, 2)];
    let goals = [g.cell(1, 2), g.cell(1, 0)];
    assert_eq!(brute_force_soc(&g, &starts, &goals), 7);
}

#[test]
fn refinement_never_worsens_the_sum_of_costs_and_records_both_plans() {
    let mut rng = Rng::from_keys(&[43]);
    let mut l = Lacam::default();
    let mut r = Lacam {
        options: Options {
            refine: true,
            ..Options::default()
        },
        ..Lacam::default()
    };
    let mut d = DistTable::default();
    // A node budget only, so the refined plan is a function of the stream.
    let budget = Budget {
        max_nodes: 5_000,
        max_seconds: 0.0,
    };
    let (mut cheaper, mut solved) = (0, 0);
    let (mut first_total, mut final_total) = (0u64, 0u64);
    for k in 0..30u64 {
        let size = 6 + (k % 4) as usize;
        let g = random_grid(size, size, 0.2, Placement::Exact, &mut rng).unwrap();
        let agents = (g.free_cells() / 4).max(2);
        let (starts, goals) = random_agents(&g, agents, &mut rng).unwrap();
        d.rebuild(&g, &goals);
        let first = l.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[k]), budget);
        let out = r.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[k]), budget);
        if first.status == Status::Unsolvable {
            assert_eq!(out.status, Status::Unsolvable, "instance {k}");
            assert_eq!(out.final_solution_soc, 0);
            continue;
        }
        if first.status != Status::Solved {
            continue;
        }
        assert_eq!(out.status, Status::Solved, "instance {k}: {out:?}");
        solved += 1;
        // Without refinement the first plan is the plan.
        let plain = l.plan_paths();
        assert_eq!(first.first_solution_soc, plan_soc(&plain, &goals));
        assert_eq!(first.final_solution_soc, first.first_solution_soc);
        assert_eq!(first.final_solution_s, first.first_solution_s);
        assert_eq!(l.first_plan_steps(), l.plan_steps());
        let plan = r.plan_paths();
        validate_solution(&g, &starts, Some(&goals), &plan).unwrap();
        assert_eq!(
            out.final_solution_soc,
            plan_soc(&plan, &goals),
            "instance {k}"
        );
        assert!(
            out.final_solution_soc <= out.first_solution_soc,
            "instance {k}: {out:?}"
        );
        assert!(out.first_solution_s <= out.final_solution_s);
        assert!(out.final_solution_s <= out.seconds);
        let lb: u32 = (0..starts.len()).map(|i| d.dist(i, starts[i])).sum();
        assert!(out.final_solution_soc >= lb);
        cheaper += (out.final_solution_soc < out.first_solution_soc) as usize;
        first_total += first.final_solution_soc as u64;
        final_total += out.final_solution_soc as u64;
        // The same stream and node budget give the same plan.
        let again = r.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[k]), budget);
        let untimed = |o: Outcome| Outcome {
            seconds: 0.0,
            first_solution_s: 0.0,
            final_solution_s: 0.0,
            ..o
        };
        assert_eq!(untimed(again), untimed(out), "instance {k}");
        assert_eq!(r.plan_paths(), plan, "instance {k}");
    }
    eprintln!(
        "refinement lowered {cheaper} of {solved} plans' sum of costs, {first_total} -> {final_total} in all"
    );
    assert!(
        solved >= 20 && cheaper >= solved / 2,
        "{cheaper} of {solved}"
    );
    assert!(final_total < first_total);
}

#[test]
fn refinement_reaches_the_optimal_sum_of_costs_on_a_small_instance() {
    // Five agents on a 2x3 grid with one free cell, each going to the far side: the
    // first solutions shuffle them around; exhausting the search (no budget) finds a
    // plan of the optimal sum of costs (brute force) from every seed.
    let g = Grid::from_ascii("...\n...\n").unwrap();
    let starts = [
        g.cell(0, 0),
        g.cell(0, 1),
        g.cell(0, 2),
        g.cell(1, 2),
        g.cell(1, 1),
    ];
    let goals = [
        g.cell(1, 2),
        g.cell(1, 1),
        g.cell(1, 0),
        g.cell(0, 0),
        g.cell(0, 1),
    ];
    let optimum = brute_force_soc(&g, &starts, &goals);
    let mut d = DistTable::default();
    d.rebuild(&g, &goals);
    let lb: u32 = (0..starts.len()).map(|i| d.dist(i, starts[i])).sum();
    let mut socs = vec![];
    for seed in 0..6 {
        let mut r = Lacam {
            options: Options {
                refine: true,
                ..Options::default()
            },
            ..Lacam::default()
        };
        let budget = Budget {
            max_nodes: 0,
            max_seconds: 0.0,
        };
        let out = r.solve(
            &g,
            &d,
            &starts,
            &goals,
            &mut Rng::from_keys(&[seed]),
            budget,
        );
        assert_eq!(out.status, Status::Solved);
        let plan = r.plan_paths();
        validate_solution(&g, &starts, Some(&goals), &plan).unwrap();
        assert_eq!(out.final_solution_soc, plan_soc(&plan, &goals));
        socs.push((out.first_solution_soc, out.final_solution_soc));
    }
    eprintln!("optimum {optimum}, lower bound {lb}; first / refined per seed: {socs:?}");
    assert!(optimum > lb);
    assert!(socs.iter().all(|s| s.1 == optimum), "{socs:?}");
    assert!(socs.iter().any(|s| s.0 > optimum), "{socs:?}");
}

/// Iterative refinement beside LaCAM* lowers the refined plans' sum of costs below
/// LaCAM*'s alone under the same node budget, keeps them valid, and (a node budget
/// only) gives the same plan from the same stream, reusing the search state.
#[test]
fn iterative_refinement_lowers_the_refined_sum_of_costs_reproducibly() {
    let mut rng = Rng::from_keys(&[44]);
    let refining = |iterative_refinement| Lacam {
        options: Options {
            refine: true,
            iterative_refinement,
            ..Options::default()
        },
        ..Lacam::default()
    };
    let (mut with, mut without) = (refining(true), refining(false));
    let mut d = DistTable::default();
    let budget = Budget {
        max_nodes: 3_000,
        max_seconds: 0.0,
    };
    let (mut lower, mut solved, mut totals) = (0, 0, [0u64; 2]);
    for k in 0..12u64 {
        let g = random_grid(20, 20, 0.2, Placement::Exact, &mut rng).unwrap();
        let (starts, goals) = random_agents(&g, 60, &mut rng).unwrap();
        d.rebuild(&g, &goals);
        let a = with.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[k]), budget);
        let b = without.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[k]), budget);
        if a.status != Status::Solved || b.status != Status::Solved {
            continue;
        }
        solved += 1;
        let plan = with.plan_paths();
        validate_solution(&g, &starts, Some(&goals), &plan).unwrap();
        assert_eq!(
            a.final_solution_soc,
            plan_soc(&plan, &goals),
            "instance {k}"
        );
        assert_eq!(a.first_solution_soc, b.first_solution_soc, "instance {k}");
        lower += (a.final_solution_soc < b.final_solution_soc) as usize;
        totals[0] += a.final_solution_soc as u64;
        totals[1] += b.final_solution_soc as u64;
        let again = with.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[k]), budget);
        assert_eq!(
            again.final_solution_soc, a.final_solution_soc,
            "instance {k}"
        );
        assert_eq!(with.plan_paths(), plan, "instance {k}");
    }
    eprintln!("lower in {lower} of {solved}; sums of costs with / without {totals:?}");
    assert!(
        solved >= 8 && lower * 10 >= solved * 8,
        "{lower} of {solved}"
    );
    assert!(totals[0] * 100 < totals[1] * 98, "{totals:?}");
}

/// Under a step limit a plan within it ranks above any plan past it, and plans on the
/// same side of it rank by their sum of costs (and without a limit by that alone).
#[test]
fn plans_within_the_step_limit_rank_first() {
    let mut l = Lacam {
        step_limit: 12,
        ..Lacam::default()
    };
    // Configurations count timesteps + 1.
    assert!(l.plan_key(13, 900) < l.plan_key(14, 100));
    assert!(l.plan_key(14, 100) < l.plan_key(20, 90));
    assert!(l.plan_key(10, 80) < l.plan_key(13, 90));
    assert!(l.within_step_limit(13) && !l.within_step_limit(14));
    l.step_limit = 0;
    assert!(l.plan_key(20, 90) < l.plan_key(13, 900));
    assert!(l.within_step_limit(1000));
}
