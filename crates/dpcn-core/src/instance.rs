//! Instances (a map, starts and goals) and where they come from: random evaluation maps,
//! the training sampler (maps from `mapgen`), and fixed lists (docs/design.md, conventions, "Training instances", "Random
//! evaluation maps", "Evaluation instances"). Every generated instance is a pure
//! function of (source, seed, index).

use std::sync::Arc;

use crate::error::{Error, Result};
use crate::grid::{Cell, Grid, NONE};
use crate::lifelong::GoalSequences;
use crate::mapgen::{check_density, largest_component, random_grid, training_grid, Placement};
use crate::movingai::ScenEntry;
use crate::rng::{Rng, Stream};
use crate::structured::training_structured_grid;

/// One MAPF problem: a shared map and one start and goal per agent.
#[derive(Debug, Clone)]
pub struct Instance {
    pub grid: Arc<Grid>,
    pub starts: Vec<Cell>,
    pub goals: Vec<Cell>,
}

impl Instance {
    pub fn agents(&self) -> usize {
        self.starts.len()
    }

    /// Same number of starts and goals, at least one agent, every cell inside the map
    /// and free, starts distinct, goals distinct. Reachability is not checked: the
    /// generators guarantee it and benchmark scenarios are built that way.
    pub fn validate(&self) -> Result<()> {
        if self.starts.len() != self.goals.len() {
            return Err(Error::config(
                "goals",
                self.goals.len(),
                format!(
                    "{} starts but {} goals",
                    self.starts.len(),
                    self.goals.len()
                ),
            ));
        }
        if self.starts.is_empty() {
            return Err(Error::config(
                "agents",
                0,
                "an instance needs at least one agent",
            ));
        }
        check_cells(&self.grid, "starts", &self.starts)?;
        check_cells(&self.grid, "goals", &self.goals)
    }

    /// The instance of parsed scenario rows (already checked against `grid` by
    /// `movingai::parse_scen`).
    pub fn from_scen(grid: Arc<Grid>, entries: &[ScenEntry]) -> Instance {
        Instance {
            grid,
            starts: entries.iter().map(|e| e.start).collect(),
            goals: entries.iter().map(|e| e.goal).collect(),
        }
    }
}

/// In range, free, distinct; errors name the agent.
fn check_cells(grid: &Grid, name: &str, cells: &[Cell]) -> Result<()> {
    let mut owner = vec![NONE; grid.cells()];
    for (i, &c) in cells.iter().enumerate() {
        if c as usize >= grid.cells() {
            return Err(Error::value(
                name,
                i,
                format!(
                    "agent {i}: cell {c} is outside the {}x{} map",
                    grid.height, grid.width
                ),
            ));
        }
        let (r, col) = grid.row_col(c);
        if !grid.is_free(c) {
            return Err(Error::value(
                name,
                i,
                format!("agent {i}: cell (row {r}, col {col}) is an obstacle"),
            ));
        }
        let other = owner[c as usize];
        if other != NONE {
            return Err(Error::value(
                name,
                i,
                format!("agent {i}: cell (row {r}, col {col}) is also used by agent {other}"),
            ));
        }
        owner[c as usize] = i as u32;
    }
    Ok(())
}

/// Distinct starts and distinct goals on the largest connected region, uniformly.
/// Another agent's goal may be a start; an agent's own goal differs from its start
/// whenever the region has more than one cell.
pub fn random_agents(grid: &Grid, agents: usize, rng: &mut Rng) -> Result<(Vec<Cell>, Vec<Cell>)> {
    let region = largest_component(grid);
    let k = region.len();
    if agents == 0 || agents > k {
        return Err(Error::config(
            "agents",
            agents,
            format!(
                "need between 1 and {k} agents: only {k} free cells in the largest connected region"
            ),
        ));
    }
    let mut pool = region.clone();
    for i in 0..agents {
        let j = i + rng.below((k - i) as u64) as usize;
        pool.swap(i, j);
    }
    let starts = pool[..agents].to_vec();

    let mut pool = region;
    let mut goals = Vec::with_capacity(agents);
    for (i, &start) in starts.iter().enumerate() {
        let left = k - i;
        let j = loop {
            let j = i + rng.below(left as u64) as usize;
            if pool[j] != start || left == 1 {
                break j;
            }
        };
        pool.swap(i, j);
        goals.push(pool[i]);
    }
    // Only the last agent can be left with its own start; trading goals with any
    // earlier agent fixes it (that goal is not this start, and this start is no other
    // agent's start).
    let last = agents - 1;
    if k > 1 && goals[last] == starts[last] && last > 0 {
        let j = rng.below(last as u64) as usize;
        goals.swap(last, j);
    }
    Ok((starts, goals))
}

/// `count` instances on one map (a `.map` file without a `.scen`): instance g gets random
/// agents from the (seed, g) instance stream, so the list is a pure function of its inputs.
/// The instances are drawn when an episode needs them, not here: on a large map an
/// eager list of thousands took minutes before the first step.
pub fn random_agents_list(
    grid: Arc<Grid>,
    agents: usize,
    count: u64,
    seed: u64,
) -> Result<InstanceSource> {
    let source = InstanceSource::OnMap {
        grid,
        agents,
        count: count.max(1),
        seed,
    };
    source.validate()?;
    Ok(source)
}

/// Instance g of an `OnMap` source.
fn on_map_instance(grid: &Arc<Grid>, agents: usize, seed: u64, g: u64) -> Result<Instance> {
    let mut rng = Rng::stream(seed, g, Stream::Instance);
    let (starts, goals) = random_agents(grid, agents, &mut rng)?;
    Ok(Instance {
        grid: grid.clone(),
        starts,
        goals,
    })
}

/// Where the instances of a run come from.
#[derive(Debug, Clone)]
pub enum InstanceSource {
    /// Random maps (docs/design.md, conventions): `Exact` for evaluation; an `Independent` map too small
    /// for the agents is drawn again.
    Random {
        height: usize,
        width: usize,
        density: f64,
        placement: Placement,
        agents: usize,
    },
    /// The training sampler (`training_grid`). A map whose free region is smaller than
    /// `agents` is drawn again, so very large agent counts shift the size distribution
    /// towards the large worlds.
    ///
    /// `structured` is the share of maps drawn from the structured generators instead
    /// (`structured.rs`: rooms, mazes, warehouse shelving, chokepoints; 10-64 a side):
    /// 0 for the paper's distribution (`training`), 0.5 for `training-mixed`, 1 for
    /// `training-structured`.
    Training { agents: usize, structured: f64 },
    /// Small maps of POGEMA's scale (`training_small_grid`: 17-21 a side, half wall mazes,
    /// half random obstacles), `training-small`.
    TrainingSmall { agents: usize },
    /// A fixed list, cycled (benchmark scenarios, exported suites).
    List(Arc<Vec<Instance>>),
    /// A fixed list, cycled, with every agent's goal sequence for lifelong MAPF
    /// (POGEMA's lifelong scenarios): `sequences[k]` belongs to `list[k]`, and each
    /// sequence starts with the instance's goal.
    Sequenced {
        list: Arc<Vec<Instance>>,
        sequences: Arc<Vec<Arc<GoalSequences>>>,
    },
    /// Random agents on one map, drawn lazily (`random_agents_list`): instance g of
    /// `count` (cycled) from the (seed, g) stream, independent of the reset seed.
    OnMap {
        grid: Arc<Grid>,
        agents: usize,
        count: u64,
        seed: u64,
    },
}

/// How often a map is drawn again, from the same stream, when its connected region is
/// too small for the agents. Only independent placement can fall short: an exact map
/// always keeps at least cells - round(density x cells) free cells, all connected.
const MAX_DRAWS: usize = 100;

/// The largest training world, for the quick agent bound.
const TRAINING_MAX_CELLS: usize = 40 * 40;

impl InstanceSource {
    /// Agents per instance (a list: those of its first instance; 0 when empty).
    /// (height, width) of the maps, when all maps of the source share one size
    /// (None for the training sampler, whose sizes vary).
    pub fn map_shape(&self) -> Option<(usize, usize)> {
        match self {
            InstanceSource::Random { height, width, .. } => Some((*height, *width)),
            InstanceSource::Training { .. } | InstanceSource::TrainingSmall { .. } => None,
            InstanceSource::List(list) | InstanceSource::Sequenced { list, .. } => {
                list.first().map(|i| (i.grid.height, i.grid.width))
            }
            InstanceSource::OnMap { grid, .. } => Some((grid.height, grid.width)),
        }
    }

    pub fn agents(&self) -> usize {
        match self {
            InstanceSource::Random { agents, .. }
            | InstanceSource::Training { agents, .. }
            | InstanceSource::TrainingSmall { agents }
            | InstanceSource::OnMap { agents, .. } => *agents,
            InstanceSource::List(list) | InstanceSource::Sequenced { list, .. } => {
                list.first().map_or(0, Instance::agents)
            }
        }
    }

    /// The explicit goal sequences of instance `index` (None: the goals after the
    /// first are drawn, `lifelong.rs`).
    pub fn sequences(&self, index: u64) -> Option<Arc<GoalSequences>> {
        match self {
            InstanceSource::Sequenced { sequences, .. } if !sequences.is_empty() => {
                Some(sequences[(index % sequences.len() as u64) as usize].clone())
            }
            _ => None,
        }
    }

    /// Cheap checks that catch impossible settings before any generation.
    pub fn validate(&self) -> Result<()> {
        match self {
            InstanceSource::Random {
                height,
                width,
                density,
                agents,
                ..
            } => {
                if *height < 2 || *width < 2 {
                    return Err(Error::config(
                        "map size",
                        format!("{height}x{width}"),
                        "height and width must be at least 2",
                    ));
                }
                check_density(*density)?;
                let limit = crate::limits::MAX_RANDOM_CELLS;
                let Some(cells) = crate::limits::cells_within(*height, *width, limit) else {
                    return Err(Error::config(
                        "map size",
                        format!("{height}x{width}"),
                        format!("random maps have at most {limit} cells (2048x2048); use a .map file for larger ones"),
                    ));
                };
                let free = cells - ((density * cells as f64).round() as usize).min(cells);
                if *agents == 0 || *agents > free {
                    return Err(Error::config(
                        "agents",
                        agents,
                        format!(
                            "need between 1 and {free} agents: a {height}x{width} map at density {density} has {free} free cells"
                        ),
                    ));
                }
                Ok(())
            }
            InstanceSource::TrainingSmall { agents } => {
                let bound = crate::structured::SMALL_MIN_SIDE.pow(2) / 4;
                if *agents == 0 || *agents > bound {
                    return Err(Error::config(
                        "agents",
                        agents,
                        format!("small training maps hold between 1 and {bound} agents"),
                    ));
                }
                Ok(())
            }
            InstanceSource::Training { agents, .. } => {
                // Exact counts depend on the draw; maps too small are drawn again.
                let bound = TRAINING_MAX_CELLS / 2;
                if *agents == 0 || *agents > bound {
                    return Err(Error::config(
                        "agents",
                        agents,
                        format!("training maps hold between 1 and {bound} agents"),
                    ));
                }
                Ok(())
            }
            // The region is the same for every g, so one draw checks them all.
            InstanceSource::OnMap {
                grid, agents, seed, ..
            } => on_map_instance(grid, *agents, *seed, 0).map(|_| ()),
            InstanceSource::Sequenced { list, sequences } => {
                if sequences.len() != list.len() {
                    return Err(Error::config(
                        "goal sequences",
                        sequences.len(),
                        format!(
                            "{} sequence sets for {} instances",
                            sequences.len(),
                            list.len()
                        ),
                    ));
                }
                InstanceSource::List(list.clone()).validate()?;
                for (k, (inst, seq)) in list.iter().zip(sequences.iter()).enumerate() {
                    seq.validate(&inst.grid, &inst.goals).map_err(|e| {
                        Error::config("instances", format!("[{k}]"), format!("instance {k}: {e}"))
                    })?;
                }
                Ok(())
            }
            InstanceSource::List(list) => {
                let Some(first) = list.first() else {
                    return Err(Error::config("instances", 0, "the instance list is empty"));
                };
                for (k, inst) in list.iter().enumerate() {
                    inst.validate().map_err(|e| {
                        Error::config("instances", format!("[{k}]"), format!("instance {k}: {e}"))
                    })?;
                    if inst.agents() != first.agents() {
                        return Err(Error::config(
                            "instances",
                            format!("[{k}]"),
                            format!(
                                "instance {k} has {} agents but instance 0 has {}",
                                inst.agents(),
                                first.agents()
                            ),
                        ));
                    }
                }
                Ok(())
            }
        }
    }

    /// Instance number `index`: a pure function of (self, seed, index).
    pub fn instance(&self, seed: u64, index: u64) -> Result<Instance> {
        let mut rng = Rng::stream(seed, index, Stream::Instance);
        let (grid, (starts, goals)) = match self {
            InstanceSource::Random {
                height,
                width,
                density,
                placement,
                agents,
            } => draw(
                &mut rng,
                *agents,
                *placement == Placement::Independent,
                |rng| random_grid(*height, *width, *density, *placement, rng),
            )?,
            InstanceSource::Training { agents, structured } => {
                draw(&mut rng, *agents, true, |rng| {
                    // share 0 draws nothing extra, so `training` keeps its streams
                    Ok(if *structured > 0.0 && rng.next_f64() < *structured {
                        training_structured_grid(rng)
                    } else {
                        training_grid(rng)
                    })
                })?
            }
            InstanceSource::TrainingSmall { agents } => draw(&mut rng, *agents, true, |rng| {
                Ok(crate::structured::training_small_grid(rng))
            })?,
            InstanceSource::OnMap {
                grid,
                agents,
                count,
                seed,
            } => return on_map_instance(grid, *agents, *seed, index % count),
            InstanceSource::List(list) | InstanceSource::Sequenced { list, .. } => {
                if list.is_empty() {
                    return Err(Error::config("instances", 0, "the instance list is empty"));
                }
                return Ok(list[(index % list.len() as u64) as usize].clone());
            }
        };
        Ok(Instance {
            grid: Arc::new(grid),
            starts,
            goals,
        })
    }
}

type Agents = (Vec<Cell>, Vec<Cell>);

/// A map from `make` and agents on it. With `redraw`, the map is drawn again (same
/// stream) while its connected region is too small, up to `MAX_DRAWS` times; the last
/// error is returned after that.
fn draw(
    rng: &mut Rng,
    agents: usize,
    redraw: bool,
    mut make: impl FnMut(&mut Rng) -> Result<Grid>,
) -> Result<(Grid, Agents)> {
    let tries = if redraw && agents > 0 { MAX_DRAWS } else { 1 };
    let mut last = None;
    for _ in 0..tries {
        let grid = make(rng)?;
        match random_agents(&grid, agents, rng) {
            Ok(a) => return Ok((grid, a)),
            Err(e) => last = Some(e),
        }
    }
    Err(last.expect("at least one draw"))
}

const SOURCE_HELP: &str =
    "expected random:HxW:DENSITY, random-independent:HxW:DENSITY, training, training-mixed, training-structured, training-small or a .map file";

/// A source from a CLI string: `random:40x40:0.3` (exact placement),
/// `random-independent:40x40:0.3`, or `training`; validated before it is returned.
pub fn parse_source(spec: &str, agents: usize) -> Result<InstanceSource> {
    let bad = |why: &str| {
        let msg = if why.is_empty() {
            SOURCE_HELP.to_string()
        } else {
            format!("{why}; {SOURCE_HELP}")
        };
        Error::config("map", spec, msg)
    };
    let training = |structured| InstanceSource::Training { agents, structured };
    let source = if spec == "training" {
        training(0.0)
    } else if spec == "training-mixed" {
        training(0.5)
    } else if spec == "training-structured" {
        training(1.0)
    } else if spec == "training-small" {
        InstanceSource::TrainingSmall { agents }
    } else {
        let parts: Vec<&str> = spec.split(':').collect();
        let placement = match parts[0] {
            "random" => Placement::Exact,
            "random-independent" => Placement::Independent,
            _ => return Err(bad("")),
        };
        if parts.len() != 3 {
            return Err(bad("expected three ':'-separated parts"));
        }
        let size = |s: &str| s.trim().parse::<usize>().ok();
        let (height, width) = match parts[1].split_once(['x', 'X']) {
            Some((h, w)) => match (size(h), size(w)) {
                (Some(h), Some(w)) => (h, w),
                _ => return Err(bad(&format!("bad size '{}'", parts[1]))),
            },
            None => return Err(bad(&format!("bad size '{}'", parts[1]))),
        };
        let density = parts[2]
            .trim()
            .parse::<f64>()
            .map_err(|_| bad(&format!("bad density '{}'", parts[2])))?;
        InstanceSource::Random {
            height,
            width,
            density,
            placement,
            agents,
        }
    };
    source.validate()?;
    Ok(source)
}

/// The instance source of a run, as the CLIs name it: `map` is a source spec
/// (`parse_source`) or a MovingAI `.map` file; `scen` the `.scen` with the starts and goals
/// (its first `agents` rows; only with a `.map`). A `.map` without `.scen` gets `count`
/// instances with random agents drawn from `seed` (`random_agents_list`). The one place
/// that rule lives: `dpcn-rollout` and the Python env both call it.
pub fn build_source(
    map: &str,
    scen: Option<&str>,
    agents: usize,
    count: u64,
    seed: u64,
) -> Result<InstanceSource> {
    use std::path::Path;

    use crate::movingai::{read_map, read_scen};
    if map.ends_with(".map") {
        let grid = Arc::new(read_map(Path::new(map))?);
        return match scen {
            Some(scen) => {
                let entries = read_scen(Path::new(scen), &grid, Some(agents))?;
                Ok(InstanceSource::List(Arc::new(vec![Instance::from_scen(
                    grid, &entries,
                )])))
            }
            None => random_agents_list(grid, agents, count, seed),
        };
    }
    if let Some(scen) = scen {
        return Err(Error::config(
            "scen",
            scen,
            "needs map=FILE.map (--map FILE.map): a .scen belongs to a MovingAI map",
        ));
    }
    parse_source(map, agents)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agents_are_distinct() {
        for seed in 0..100 {
            let mut rng = Rng::from_keys(&[seed]);
            let g = random_grid(10, 10, 0.3, Placement::Exact, &mut rng).unwrap();
            let free = largest_component(&g);
            let n = if seed % 4 == 0 {
                free.len()
            } else {
                1 + (seed as usize % 30)
            };
            let (s, gl) = random_agents(&g, n, &mut rng).unwrap();
            let inst = Instance {
                grid: Arc::new(g),
                starts: s.clone(),
                goals: gl.clone(),
            };
            inst.validate().unwrap();
            assert!(s.iter().chain(&gl).all(|c| free.binary_search(c).is_ok()));
            assert!(s.iter().zip(&gl).all(|(a, b)| a != b), "seed {seed}");
        }
        let g = Grid::from_ascii("..@\n").unwrap();
        let mut rng = Rng::from_keys(&[1]);
        let e = random_agents(&g, 3, &mut rng).unwrap_err().to_string();
        assert!(
            e.contains("only 2 free cells in the largest connected region"),
            "{e}"
        );
        assert!(random_agents(&g, 0, &mut rng).is_err());
        let one = Grid::from_ascii(".").unwrap();
        let (s, gl) = random_agents(&one, 1, &mut rng).unwrap();
        assert_eq!((s, gl), (vec![0], vec![0]));
    }

    #[test]
    fn validate_names_the_agent() {
        let grid = Arc::new(Grid::from_ascii("...\n.@.\n").unwrap());
        let inst = |s: Vec<Cell>, g: Vec<Cell>| Instance {
            grid: grid.clone(),
            starts: s,
            goals: g,
        };
        let msg = |i: Instance| i.validate().unwrap_err().to_string();
        assert!(inst(vec![0, 1], vec![2, 3]).validate().is_ok());
        assert!(msg(inst(vec![0], vec![2, 3])).contains("1 starts but 2 goals"));
        assert!(msg(inst(vec![], vec![])).contains("at least one agent"));
        assert!(msg(inst(vec![0, 9], vec![2, 3])).contains("`starts`[1]"));
        assert!(msg(inst(vec![0, 4], vec![2, 3])).contains("obstacle"));
        let e = msg(inst(vec![0, 1], vec![2, 2]));
        assert!(e.contains("`goals`[1]") && e.contains("agent 0"), "{e}");
    }

    #[test]
    fn build_source_takes_specs_and_refuses_a_scen_without_a_map_file() {
        let s = build_source("random:20x30:0.3", None, 5, 10, 0).unwrap();
        assert_eq!((s.agents(), s.map_shape()), (5, Some((20, 30))));
        assert_eq!(
            build_source("training", None, 4, 1, 0).unwrap().map_shape(),
            None
        );
        let e = build_source("random:8x8:0.1", Some("a.scen"), 2, 1, 0).unwrap_err();
        assert!(e.to_string().contains("needs map=FILE.map"), "{e}");
        assert!(build_source("nonsense", None, 2, 1, 0).is_err());
    }

    #[test]
    fn sources_are_pure_functions() {
        let sources = [
            parse_source("random:20x30:0.3", 16).unwrap(),
            parse_source("random-independent:20x20:0.2", 16).unwrap(),
            parse_source("training", 8).unwrap(),
        ];
        for src in &sources {
            let a = src.instance(3, 7).unwrap();
            let b = src.instance(3, 7).unwrap();
            let c = src.instance(3, 8).unwrap();
            let d = src.instance(4, 7).unwrap();
            a.validate().unwrap();
            assert_eq!(a.agents(), src.agents());
            assert_eq!(
                (&a.grid, &a.starts, &a.goals),
                (&b.grid, &b.starts, &b.goals)
            );
            assert_ne!((&a.grid, &a.starts), (&c.grid, &c.starts));
            assert_ne!((&a.grid, &a.starts), (&d.grid, &d.starts));
        }
        let a = sources[0].instance(1, 1).unwrap();
        assert_eq!((a.grid.height, a.grid.width), (20, 30));

        let list = InstanceSource::List(Arc::new(vec![
            a.clone(),
            sources[0].instance(1, 2).unwrap(),
        ]));
        list.validate().unwrap();
        assert_eq!(list.agents(), 16);
        let x = list.instance(99, 2).unwrap();
        assert!(Arc::ptr_eq(&x.grid, &a.grid));
        assert_eq!(x.starts, a.starts);
    }

    #[test]
    fn source_validation() {
        let e = |s: &str, n: usize| parse_source(s, n).unwrap_err().to_string();
        assert!(e("random:40x40:1.5", 8).contains("density"));
        assert!(e("random:1x40:0.1", 8).contains("at least 2"));
        assert!(e("random:10x10:0.5", 51).contains("50 free cells"));
        assert!(parse_source("random:10x10:0.5", 50).is_ok());
        assert!(e("training", 0).contains("agents"));
        assert!(e("random:40x:0.3", 8).contains("bad size '40x'"));
        assert!(e("random:40x40:abc", 8).contains("bad density"));
        assert!(e("random:40x40", 8).contains("expected random:HxW:DENSITY"));
        let msg = e("maps/x.txt", 8);
        assert!(
            msg.contains("map = maps/x.txt") && msg.contains("or a .map file"),
            "{msg}"
        );

        assert!(InstanceSource::List(Arc::new(vec![])).validate().is_err());
        let mut rng = Rng::from_keys(&[2]);
        let g = Arc::new(random_grid(8, 8, 0.1, Placement::Exact, &mut rng).unwrap());
        let mk = |n| {
            let (starts, goals) = random_agents(&g, n, &mut rng.clone()).unwrap();
            Instance {
                grid: g.clone(),
                starts,
                goals,
            }
        };
        let list = InstanceSource::List(Arc::new(vec![mk(3), mk(3), mk(4)]));
        let msg = list.validate().unwrap_err().to_string();
        assert!(msg.contains("instance 2 has 4 agents"), "{msg}");
        let mut bad = mk(3);
        bad.goals[1] = bad.goals[0];
        let msg = InstanceSource::List(Arc::new(vec![mk(3), bad]))
            .validate()
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("instance 1") && msg.contains("agent 1"),
            "{msg}"
        );
    }
}
