//! The core's LaCAM on one MovingAI instance from several random streams, with and
//! without PIBT's swap operation: nodes, generator calls, seconds and makespan per run.
//! For the hard tail of a suite (which instance is hard for the search, and how hard).
//!
//!     cargo run --release -p dpcn-core --example lacam_seeds -- MAP SCEN AGENTS [SEEDS] [SECONDS]

use dpcn_core::dist::DistTable;
use dpcn_core::instance::Instance;
use dpcn_core::lacam::{Budget, Lacam, Options};
use dpcn_core::movingai::{read_map, read_scen};
use dpcn_core::rng::Rng;
use std::path::Path;
use std::sync::Arc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: lacam_seeds MAP SCEN AGENTS [SEEDS] [SECONDS]";
    let (map, scen, agents) = match &args[1..] {
        [m, s, a, ..] => (m, s, a.parse::<usize>()?),
        _ => return Err(usage.into()),
    };
    let seeds: u64 = args.get(4).map_or(Ok(4), |s| s.parse())?;
    let seconds: f64 = args.get(5).map_or(Ok(5.0), |s| s.parse())?;
    let grid = read_map(Path::new(map))?;
    let entries = read_scen(Path::new(scen), &grid, Some(agents))?;
    let inst = Instance::from_scen(Arc::new(grid), &entries);
    inst.validate()?;
    let mut dist = DistTable::default();
    dist.rebuild(&inst.grid, &inst.goals);
    let budget = Budget {
        max_nodes: 0,
        max_seconds: seconds,
    };
    println!("swap seed status nodes generated seconds makespan");
    for swap in [true, false] {
        for seed in 0..seeds {
            let mut l = Lacam::default();
            l.options = Options {
                swap,
                ..Options::default()
            };
            let mut rng = Rng::from_keys(&[seed]);
            let out = l.solve(
                &inst.grid,
                &dist,
                &inst.starts,
                &inst.goals,
                &mut rng,
                budget,
            );
            println!(
                "{swap} {seed} {} {} {} {:.4} {}",
                out.status.name(),
                out.nodes,
                out.generated,
                out.seconds,
                l.plan_steps().saturating_sub(1)
            );
        }
    }
    Ok(())
}
