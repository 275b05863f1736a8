use super::*;
use crate::grid::NUM_ACTIONS;
use crate::instance::random_agents;
use crate::mapgen::{random_grid, Placement};
use crate::metrics::validate_solution;
use crate::pibt::Pibt;

fn lacam(g: &Grid, starts: &[Cell], goals: &[Cell], seed: u64) -> (Outcome, Vec<Vec<Cell>>) {
    lacam_opt(g, starts, goals, seed, Options::default())
}

fn lacam_opt(
    g: &Grid,
    starts: &[Cell],
    goals: &[Cell],
    seed: u64,
    options: Options,
) -> (Outcome, Vec<Vec<Cell>>) {
    let mut d = DistTable::default();
    d.rebuild(g, goals);
    let mut l = Lacam {
        options,
        ..Lacam::default()
    };
    let mut rng = Rng::from_keys(&[seed]);
    let out = l.solve(g, &d, starts, goals, &mut rng, Budget::default());
    (out, l.plan_paths())
}

const NO_SWAP: Options = Options {
    swap: false,
    ..Options::DEFAULT
};

/// Solved, and validly, with the swap operation and without; the plan with it.
fn solved(g: &Grid, starts: &[Cell], goals: &[Cell]) -> Vec<Vec<Cell>> {
    solved_both(g, starts, goals).0
}

/// The plan with the swap operation, and the nodes created with and without it.
fn solved_both(g: &Grid, starts: &[Cell], goals: &[Cell]) -> (Vec<Vec<Cell>>, [usize; 2]) {
    let mut plans = vec![];
    let mut nodes = [0; 2];
    for (k, options) in [Options::default(), NO_SWAP].into_iter().enumerate() {
        let (out, plan) = lacam_opt(g, starts, goals, 1, options);
        assert_eq!(out.status, Status::Solved, "{options:?}: {out:?}");
        validate_solution(g, starts, Some(goals), &plan).unwrap();
        nodes[k] = out.nodes;
        plans.push(plan);
    }
    (plans.swap_remove(0), nodes)
}

/// Does PIBT alone reach the goals within `limit` steps?
fn pibt_solves(g: &Grid, starts: &[Cell], goals: &[Cell], limit: usize) -> bool {
    let mut d = DistTable::default();
    d.rebuild(g, goals);
    let mut p = Pibt::default();
    let mut rng = Rng::from_keys(&[1]);
    let mut pos = starts.to_vec();
    let mut act = vec![0u8; pos.len()];
    for _ in 0..limit {
        if pos == goals {
            return true;
        }
        let mut occ = vec![NONE; g.cells()];
        for (i, &c) in pos.iter().enumerate() {
            occ[c as usize] = i as u32;
        }
        p.plan(g, &pos, goals, &occ, &d, &mut rng, &mut act);
        for i in 0..pos.len() {
            pos[i] = g.step(pos[i], act[i] as usize).unwrap();
        }
    }
    pos == goals
}

#[test]
fn swaps_two_agents_in_a_corridor_with_one_side_pocket() {
    // Agents stand on each other's goals; one must step into the pocket to let the
    // other pass.
    let g = Grid::from_ascii("@@.@@\n.....\n").unwrap();
    let starts = [g.cell(1, 1), g.cell(1, 2)];
    let goals = [g.cell(1, 2), g.cell(1, 1)];
    let plan = solved(&g, &starts, &goals);
    assert!(plan.len() > 3);
    // Far apart, the same swap through the pocket.
    let starts = [g.cell(1, 0), g.cell(1, 4)];
    let goals = [g.cell(1, 4), g.cell(1, 0)];
    // PIBT alone oscillates here: each agent in turn pushes the other back.
    assert!(!pibt_solves(&g, &starts, &goals, 200));
    solved(&g, &starts, &goals);
}

#[test]
fn rotates_four_agents_in_a_full_2x2_block() {
    let g = Grid::from_ascii("..\n..\n").unwrap();
    let ring = [g.cell(0, 0), g.cell(0, 1), g.cell(1, 1), g.cell(1, 0)];
    let goals = [ring[1], ring[2], ring[3], ring[0]];
    let plan = solved(&g, &ring, &goals);
    assert_eq!(plan.len(), 2, "one simultaneous rotation");
    // Half a turn: two rotations.
    let goals = [ring[2], ring[3], ring[0], ring[1]];
    assert_eq!(solved(&g, &ring, &goals).len(), 3);
}

#[test]
fn pushes_a_blocker_out_of_a_dead_end() {
    let g = Grid::from_ascii("....\n@.@@\n@.@@\n").unwrap();
    let starts = [g.cell(2, 1), g.cell(1, 1)];
    let goals = [g.cell(0, 3), g.cell(2, 1)];
    // Agent 1's goal is where agent 0 starts, deep in the dead end: both must leave
    // and come back in the other order.
    solved(&g, &starts, &goals);
}

#[test]
fn lets_an_agent_parked_on_its_goal_in_a_dead_end_make_way() {
    // Agent 1 rests on its goal at the mouth of the dead end whose tip is agent 0's
    // goal (PIBT alone livelocks; PIBT with swap solves it, see pibt.rs).
    let g = Grid::from_ascii("...\n@.@\n@.@\n").unwrap();
    let starts = [g.cell(0, 0), g.cell(1, 1)];
    let goals = [g.cell(2, 1), g.cell(1, 1)];
    assert!(!pibt_solves(&g, &starts, &goals, 200));
    let plan = solved(&g, &starts, &goals);
    // Out of the way, agent 0 past it, back in: at least 4 steps.
    assert!(plan.len() >= 5, "{plan:?}");
    // Deeper: three agents parked on their goals along a dead end, a fourth must
    // reach the tip.
    let g = Grid::from_ascii(".....\n@@.@@\n@@.@@\n@@.@@\n@@.@@\n").unwrap();
    let starts = [g.cell(0, 0), g.cell(1, 2), g.cell(2, 2), g.cell(3, 2)];
    let goals = [g.cell(4, 2), g.cell(1, 2), g.cell(2, 2), g.cell(3, 2)];
    let (_, nodes) = solved_both(&g, &starts, &goals);
    // With the swap the generator walks the parked agents out and back; without it
    // the search must find every such move by backtracking.
    assert!(nodes[0] < nodes[1], "nodes with / without swap: {nodes:?}");
}

#[test]
fn reports_unsolvable_instances() {
    // Two agents swapping in a corridor with no room to pass.
    let g = Grid::from_ascii("...\n").unwrap();
    let starts = [g.cell(0, 0), g.cell(0, 1)];
    let goals = [g.cell(0, 1), g.cell(0, 0)];
    let (out, plan) = lacam(&g, &starts, &goals, 3);
    assert_eq!(out.status, Status::Unsolvable);
    assert!(plan.is_empty());
    // Three agents on a 2x2 ring can only rotate, so a swap of two is impossible.
    let g = Grid::from_ascii("..\n..\n").unwrap();
    let starts = [g.cell(0, 0), g.cell(0, 1), g.cell(1, 1)];
    let goals = [g.cell(0, 1), g.cell(0, 0), g.cell(1, 1)];
    for options in [Options::default(), NO_SWAP] {
        let (out, plan) = lacam_opt(&g, &starts, &goals, 3, options);
        assert_eq!(out.status, Status::Unsolvable, "{options:?}: {out:?}");
        assert!(plan.is_empty());
    }
}

#[test]
fn a_node_budget_ends_the_search() {
    let g = Grid::from_ascii("...\n").unwrap();
    let starts = [g.cell(0, 0), g.cell(0, 1)];
    let goals = [g.cell(0, 1), g.cell(0, 0)];
    let mut d = DistTable::default();
    d.rebuild(&g, &goals);
    let mut l = Lacam::default();
    let budget = Budget {
        max_nodes: 2,
        max_seconds: 0.0,
    };
    let out = l.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[1]), budget);
    assert_eq!(out.status, Status::BudgetExceeded);
}

#[test]
fn random_dense_instances_are_solved_validly_and_reproducibly() {
    let mut rng = Rng::from_keys(&[42]);
    let mut l = Lacam::default();
    let mut d = DistTable::default();
    let budget = Budget {
        max_nodes: 20_000,
        max_seconds: 0.0,
    };
    let mut stats = [0usize; 3];
    for k in 0..40u64 {
        let size = 6 + (k % 5) as usize;
        let g = random_grid(size, size, 0.2, Placement::Exact, &mut rng).unwrap();
        let agents = (g.free_cells() / 4).max(2);
        let (starts, goals) = random_agents(&g, agents, &mut rng).unwrap();
        d.rebuild(&g, &goals);
        let out = l.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[k]), budget);
        stats[out.status as usize] += 1;
        if out.status != Status::Solved {
            continue;
        }
        let plan = l.plan_paths();
        validate_solution(&g, &starts, Some(&goals), &plan).unwrap();
        // The same stream gives the same plan.
        let again = l.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[k]), budget);
        assert_eq!(again.status, Status::Solved);
        assert_eq!(l.plan_paths(), plan, "instance {k}");
    }
    eprintln!("solved, unsolvable, over budget: {stats:?}");
    assert!(stats[0] >= 30, "{stats:?}");
}

#[test]
fn a_scatter_search_without_a_plan_starts_over_as_the_plain_search() {
    // Past SCATTER_SHARE of its node budget without a plan, the scatter-guided search
    // starts over as the plain search (same stream): wherever the plain search needs
    // no more than the budget left, the two give the same plan.
    let mut rng = Rng::from_keys(&[7]);
    let (mut plain, mut scattered) = (Lacam::default(), Lacam::default());
    plain.options.scatter = false;
    let mut d = DistTable::default();
    let budget = Budget {
        max_nodes: 400,
        max_seconds: 0.0,
    };
    let (mut fell_back, mut compared) = (0, 0);
    for k in 0..60u64 {
        let g = random_grid(9, 9, 0.2, Placement::Exact, &mut rng).unwrap();
        let (starts, goals) = random_agents(&g, g.free_cells() / 2, &mut rng).unwrap();
        d.rebuild(&g, &goals);
        let p = plain.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[k]), budget);
        let s = scattered.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[k]), budget);
        let before = scattered.scatter_fallback_nodes();
        assert!(s.nodes <= budget.max_nodes, "instance {k}: {s:?}");
        if before == 0 {
            continue;
        }
        fell_back += 1;
        assert!(before as f64 >= SCATTER_SHARE * budget.max_nodes as f64);
        assert_eq!(
            s.nodes,
            before + p.nodes.min(budget.max_nodes - before),
            "instance {k}"
        );
        if p.status == Status::Solved && p.nodes + before < budget.max_nodes {
            compared += 1;
            assert_eq!(s.status, Status::Solved, "instance {k}");
            assert_eq!(scattered.plan_paths(), plain.plan_paths(), "instance {k}");
        }
    }
    eprintln!("fell back {fell_back}, same plan as the plain search {compared}");
    assert!(compared >= 3, "fell back {fell_back}, compared {compared}");
}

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

/// A refining search whose plan stays past the step limit ends at `restart_after` with
/// that plan (for its caller to start over), not at the end of its budget: the time
/// bound under a time budget, the node bound (reproducibly) under a node budget; one
/// whose plan fits refines on.
#[test]
fn a_refining_search_past_the_step_limit_ends_at_its_restart_bound() {
    let mut rng = Rng::from_keys(&[45]);
    let g = random_grid(20, 20, 0.2, Placement::Exact, &mut rng).unwrap();
    let (starts, goals) = random_agents(&g, 60, &mut rng).unwrap();
    let mut d = DistTable::default();
    d.rebuild(&g, &goals);
    let lb = (0..starts.len())
        .map(|i| d.dist(i, starts[i]))
        .max()
        .unwrap() as usize;
    assert!(lb > 2);
    let run = |step_limit: usize, budget: Budget, restart_after: Option<Budget>| {
        let mut l = Lacam {
            options: Options {
                refine: true,
                ..Options::default()
            },
            step_limit,
            restart_after,
            ..Lacam::default()
        };
        let out = l.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[1]), budget);
        validate_solution(&g, &starts, Some(&goals), &l.plan_paths()).unwrap();
        (out, l.plan_paths())
    };
    let timed = Budget {
        max_nodes: 0,
        max_seconds: 3.0,
    };
    let after_s = Some(Budget {
        max_nodes: 0,
        max_seconds: 0.1,
    });
    // No plan can take fewer timesteps than the farthest agent's distance.
    let (out, plan) = run(lb - 1, timed, after_s);
    assert_eq!(out.status, Status::Solved);
    assert!(plan.len() - 1 > lb - 1);
    assert!(out.seconds < 1.5, "ended after {} s", out.seconds);
    // Without a restart bound the search past the limit keeps its whole budget.
    let short = Budget {
        max_nodes: 0,
        max_seconds: 0.5,
    };
    let (out, _) = run(lb - 1, short, None);
    assert!(out.seconds > 0.45, "ended after {} s", out.seconds);
    // A limit the plans meet: the budget is refinement's.
    let (out, plan) = run(4 * lb, timed, after_s);
    assert!(plan.len() - 1 <= 4 * lb);
    assert!(out.seconds > 2.5, "ended after {} s", out.seconds);
    // Under a node budget the node bound ends it, and the plan is the stream's.
    let nodes = Budget {
        max_nodes: 200_000,
        max_seconds: 0.0,
    };
    let after_nodes = Some(Budget {
        max_nodes: 2_000,
        max_seconds: 0.0,
    });
    let (out, plan) = run(lb - 1, nodes, after_nodes);
    assert_eq!(out.status, Status::Solved);
    assert!(
        out.nodes >= 2_000 && out.nodes < 4_000,
        "{} nodes",
        out.nodes
    );
    assert_eq!(run(lb - 1, nodes, after_nodes).1, plan);
}

/// With refinement, a node budget binds beside a time budget far longer than the search
/// needs: iterative refinement alone stops once it is idle, as without a clock, instead
/// of running to the clock (it used to run the whole 30 s).
#[test]
fn a_node_budget_binds_a_refining_search_under_a_long_clock() {
    let mut rng = Rng::from_keys(&[46]);
    let g = random_grid(20, 20, 0.2, Placement::Exact, &mut rng).unwrap();
    let (starts, goals) = random_agents(&g, 60, &mut rng).unwrap();
    let mut d = DistTable::default();
    d.rebuild(&g, &goals);
    let mut l = Lacam {
        options: Options {
            refine: true,
            ..Options::default()
        },
        ..Lacam::default()
    };
    let budget = Budget {
        max_nodes: 3_000,
        max_seconds: 30.0,
    };
    let out = l.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[1]), budget);
    assert_eq!(out.status, Status::Solved, "{out:?}");
    validate_solution(&g, &starts, Some(&goals), &l.plan_paths()).unwrap();
    assert!(out.nodes <= 3_000, "{out:?}");
    assert!(out.seconds < 10.0, "ended after {} s", out.seconds);
}

/// The time budget is read between the PIBT runs of one node, so a node of many runs
/// over many agents cannot carry the search far past its clock; the plan of a search
/// cut there is not used.
#[test]
fn the_clock_is_read_inside_a_nodes_pibt_runs() {
    let mut rng = Rng::from_keys(&[47]);
    let g = random_grid(64, 64, 0.1, Placement::Exact, &mut rng).unwrap();
    let (starts, goals) = random_agents(&g, 1_500, &mut rng).unwrap();
    let mut d = DistTable::default();
    d.rebuild(&g, &goals);
    let mut l = Lacam {
        options: Options {
            pibt_runs: MAX_PIBT_RUNS,
            scatter: false,
            ..Options::default()
        },
        ..Lacam::default()
    };
    let budget = Budget {
        max_nodes: 0,
        max_seconds: 0.1,
    };
    let out = l.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[1]), budget);
    eprintln!("{out:?}");
    assert_eq!(out.status, Status::BudgetExceeded, "{out:?}");
    assert!(l.plan_paths().is_empty());
    assert!(out.seconds < 1.0, "ended after {} s", out.seconds);
}

#[test]
fn budgets_without_any_limit_and_too_many_runs_are_refused() {
    let none = Budget {
        max_nodes: 0,
        max_seconds: 0.0,
    };
    let e = none.check().unwrap_err().to_string();
    assert!(
        e.contains("lacam-nodes") && e.contains("no budget at all"),
        "{e}"
    );
    assert!(Budget::default().check().is_ok());
    let many = Options {
        pibt_runs: MAX_PIBT_RUNS + 1,
        ..Options::default()
    };
    let e = many.check().unwrap_err().to_string();
    assert!(e.contains("lacam-pibt-runs") && e.contains("1000"), "{e}");
}

/// Paths that take more than their share of the time budget to build are dropped, and
/// the plain search runs on its own stream with the rest of the budget: the same plan
/// as LaCAM without the scatter, where before the build could take the whole budget
/// (10,000 agents on iron_harvest: one node in 120 s).
#[test]
fn paths_past_their_share_of_the_time_leave_the_plain_search_the_rest() {
    let mut rng = Rng::from_keys(&[77]);
    let g = random_grid(96, 96, 0.05, Placement::Exact, &mut rng).unwrap();
    let (starts, goals) = random_agents(&g, 800, &mut rng).unwrap();
    let mut d = DistTable::default();
    d.rebuild(&g, &goals);
    // how long the paths take here, alone
    let t = Instant::now();
    let mut s = Scatter::default();
    assert!(s.build(
        &g,
        &d,
        &starts,
        &goals,
        &mut Rng::from_keys(&[1]),
        &mut || false
    ));
    let build_s = t.elapsed().as_secs_f64();
    // a budget whose share is half of that: the build cannot finish in it
    let budget = Budget {
        max_seconds: 5.0 * build_s,
        max_nodes: 0,
    };
    let run = |scatter: bool| {
        let mut l = Lacam {
            options: Options {
                scatter,
                ..Options::DEFAULT
            },
            ..Lacam::default()
        };
        let out = l.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[5]), budget);
        (out, l.plan_paths())
    };
    let (plain, plain_paths) = run(false);
    let (out, paths) = run(true);
    assert_eq!(
        plain.status,
        Status::Solved,
        "the plain search within {budget:?}"
    );
    assert_eq!(
        out.status,
        Status::Solved,
        "{out:?} (paths alone took {build_s:.3} s)"
    );
    assert_eq!(paths, plain_paths);
}
