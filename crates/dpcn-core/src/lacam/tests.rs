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
    // how long the paths take here, alone: the fastest of three builds, so that a
    // busy machine does not make the share below long enough for the build
    let mut build_s = f64::MAX;
    for _ in 0..3 {
        let t = Instant::now();
        let mut s = Scatter::default();
        let mut never = || false;
        assert!(s.build(
            &g,
            &d,
            &starts,
            &goals,
            &mut Rng::from_keys(&[1]),
            &mut never
        ));
        build_s = build_s.min(t.elapsed().as_secs_f64());
    }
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
