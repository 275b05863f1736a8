use super::*;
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
fn refinement_never_lengthens_the_first_solution_and_often_shortens_it() {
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
    let (mut shorter, mut solved) = (0, 0);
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
            continue;
        }
        if first.status != Status::Solved {
            continue;
        }
        assert_eq!(out.status, Status::Solved, "instance {k}: {out:?}");
        solved += 1;
        let plan = r.plan_paths();
        validate_solution(&g, &starts, Some(&goals), &plan).unwrap();
        assert!(r.plan_steps() <= r.first_plan_steps(), "instance {k}");
        // Rewriting parents before the first goal only shortens it too.
        assert!(r.first_plan_steps() <= l.plan_steps(), "instance {k}");
        assert_eq!(l.first_plan_steps(), l.plan_steps());
        shorter += (r.plan_steps() < l.plan_steps()) as usize;
        // Makespan lower bound: the farthest agent.
        let lb = (0..starts.len())
            .map(|i| d.dist(i, starts[i]))
            .max()
            .unwrap();
        assert!(r.plan_steps() as u32 > lb);
        let again = r.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[k]), budget);
        assert_eq!(
            again,
            Outcome {
                seconds: again.seconds,
                ..out
            }
        );
        assert_eq!(r.plan_paths(), plan, "instance {k}");
    }
    eprintln!("refinement shortened {shorter} of {solved} plans");
    assert!(solved >= 20 && shorter >= 1, "{shorter} of {solved}");
}

#[test]
fn refinement_reaches_the_optimum_on_a_small_instance() {
    // Five agents on a 2x3 grid with one free cell, each going to the far side: the
    // first solutions shuffle them around for 4-13 steps; the optimum is the lower
    // bound, 3 steps, and exhausting the search finds it from every seed.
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
    let mut d = DistTable::default();
    d.rebuild(&g, &goals);
    let mut steps = vec![];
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
        validate_solution(&g, &starts, Some(&goals), &r.plan_paths()).unwrap();
        steps.push((r.first_plan_steps(), r.plan_steps()));
    }
    eprintln!("first / refined configurations per seed: {steps:?}");
    let lb = (0..starts.len())
        .map(|i| d.dist(i, starts[i]))
        .max()
        .unwrap();
    assert_eq!(lb, 3);
    assert!(steps.iter().all(|s| s.1 == 4), "{steps:?}");
    assert!(steps.iter().any(|s| s.0 > 4), "{steps:?}");
}
