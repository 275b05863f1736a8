//! Instances (a map, starts and goals) and where they come from: random evaluation maps,
//! the training sampler, and fixed lists (DESIGN §2, "Training instances", "Random
//! evaluation maps", "Evaluation instances"). Every generated instance is a pure
//! function of (source, seed, index).

use std::collections::VecDeque;
use std::sync::Arc;

use crate::error::{Error, Result};
use crate::grid::{Cell, Grid, NONE, NUM_ACTIONS};
use crate::movingai::ScenEntry;
use crate::rng::{Rng, Stream};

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

/// How obstacles are placed on a random map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Placement {
    /// Exactly round(density x cells) obstacles, uniformly (evaluation maps).
    Exact,
    /// Each cell blocked with probability `density` (training maps).
    Independent,
}

/// Component label of every free cell (`NONE` for obstacles) and the size of each
/// component. Labels follow the smallest cell of each component, so label order is
/// cell order.
fn components(grid: &Grid) -> (Vec<u32>, Vec<usize>) {
    let mut label = vec![NONE; grid.cells()];
    let mut sizes = Vec::new();
    let mut stack = Vec::new();
    for seed in 0..grid.cells() as Cell {
        if !grid.is_free(seed) || label[seed as usize] != NONE {
            continue;
        }
        let l = sizes.len() as u32;
        let mut size = 0;
        label[seed as usize] = l;
        stack.push(seed);
        while let Some(c) = stack.pop() {
            size += 1;
            for a in 1..NUM_ACTIONS {
                if let Some(n) = grid.step(c, a) {
                    if label[n as usize] == NONE {
                        label[n as usize] = l;
                        stack.push(n);
                    }
                }
            }
        }
        sizes.push(size);
    }
    (label, sizes)
}

/// The 4 neighbours of `cell` inside the map, free or not.
fn neighbours(grid: &Grid, cell: Cell) -> impl Iterator<Item = Cell> + '_ {
    let (r, c) = grid.row_col(cell);
    let (h, w) = (grid.height as i64, grid.width as i64);
    crate::grid::ACTION_DELTA[1..]
        .iter()
        .filter_map(move |&(dr, dc)| {
            let (nr, nc) = (r as i64 + dr as i64, c as i64 + dc as i64);
            (nr >= 0 && nc >= 0 && nr < h && nc < w).then(|| (nr * w + nc) as Cell)
        })
}

/// Clear obstacles until the free cells form one 4-connected region.
///
/// The largest component is kept as is; a 0-1 BFS from it (entering an obstacle costs
/// 1, a free cell 0) finds, for every other component, a path that crosses the fewest
/// obstacles, and only the obstacles on those paths are cleared. Components are joined
/// nearest first and a path stops as soon as it reaches anything already joined, so a
/// cleared corridor serves every component behind it. A grid with no free cell gets its
/// centre cleared. Deterministic.
pub fn connect_free_space(grid: &mut Grid) {
    let (label, sizes) = components(grid);
    if sizes.is_empty() {
        let centre = grid.cell(grid.height / 2, grid.width / 2);
        grid.blocked[centre as usize] = false;
        return;
    }
    if sizes.len() == 1 {
        return;
    }
    // first maximum: ties go to the component holding the smallest cell
    let main =
        (0..sizes.len()).fold(0, |best, l| if sizes[l] > sizes[best] { l } else { best }) as u32;

    let n = grid.cells();
    let mut cost = vec![u32::MAX; n];
    let mut parent = vec![NONE; n];
    let mut deque = VecDeque::new();
    for c in 0..n {
        if label[c] == main {
            cost[c] = 0;
            deque.push_back(c as Cell);
        }
    }
    while let Some(c) = deque.pop_front() {
        let d = cost[c as usize];
        for nb in neighbours(grid, c) {
            let step = u32::from(grid.blocked[nb as usize]);
            if d + step < cost[nb as usize] {
                cost[nb as usize] = d + step;
                parent[nb as usize] = c;
                if step == 0 {
                    deque.push_front(nb);
                } else {
                    deque.push_back(nb);
                }
            }
        }
    }

    // one representative (smallest cell) per other component; all its cells cost the same
    let mut rep = vec![NONE; sizes.len()];
    for (c, &l) in label.iter().enumerate() {
        if l != NONE && l != main && rep[l as usize] == NONE {
            rep[l as usize] = c as Cell;
        }
    }
    let mut order: Vec<u32> = (0..sizes.len() as u32).filter(|&l| l != main).collect();
    order.sort_by_key(|&l| (cost[rep[l as usize] as usize], l));

    let mut joined = vec![false; sizes.len()];
    joined[main as usize] = true;
    let mut cleared = vec![false; n];
    for l in order {
        if joined[l as usize] {
            continue;
        }
        let mut c = rep[l as usize];
        loop {
            let cl = label[c as usize];
            if cl != NONE {
                if joined[cl as usize] && cl != l {
                    break;
                }
                joined[cl as usize] = true;
            } else if cleared[c as usize] {
                break;
            } else {
                grid.blocked[c as usize] = false;
                cleared[c as usize] = true;
            }
            c = parent[c as usize];
            debug_assert!(c != NONE, "every cell is reachable in the 0-1 BFS");
        }
    }
}

fn check_density(density: f64) -> Result<()> {
    if density.is_finite() && (0.0..1.0).contains(&density) {
        Ok(())
    } else {
        Err(Error::config(
            "density",
            density,
            "obstacle density must be a finite number in [0, 1)",
        ))
    }
}

/// Obstacles as `placement` says, before any clearing.
fn place_obstacles(grid: &mut Grid, density: f64, placement: Placement, rng: &mut Rng) {
    let n = grid.cells();
    match placement {
        Placement::Exact => {
            let k = ((density * n as f64).round() as usize).min(n);
            let mut idx: Vec<Cell> = (0..n as Cell).collect();
            for i in 0..k {
                let j = i + rng.below((n - i) as u64) as usize;
                idx.swap(i, j);
                grid.blocked[idx[i] as usize] = true;
            }
        }
        Placement::Independent => {
            for b in grid.blocked.iter_mut() {
                *b = rng.next_f64() < density;
            }
        }
    }
}

/// A random map with one connected free region; `grid.density()` afterwards gives the
/// density actually reached (clearing lowers it).
pub fn random_grid(
    height: usize,
    width: usize,
    density: f64,
    placement: Placement,
    rng: &mut Rng,
) -> Result<Grid> {
    check_density(density)?;
    let mut grid = Grid::new(height, width)?;
    place_obstacles(&mut grid, density, placement, rng);
    connect_free_space(&mut grid);
    Ok(grid)
}

/// Training world sizes and their probabilities (DESIGN §2, as SCRIMP).
const TRAINING_SIZES: [(usize, f64); 3] = [(10, 0.5), (25, 0.25), (40, 0.25)];
/// Triangular obstacle density: low, mode, high.
const TRAINING_DENSITY: (f64, f64, f64) = (0.0, 0.33, 0.5);

fn triangular(u: f64, (a, c, b): (f64, f64, f64)) -> f64 {
    let fc = (c - a) / (b - a);
    if u < fc {
        a + (u * (b - a) * (c - a)).sqrt()
    } else {
        b - ((1.0 - u) * (b - a) * (b - c)).sqrt()
    }
}

/// A training map: size from {10, 25, 40} (0.5/0.25/0.25), density triangular on
/// [0, 0.5] with mode 0.33, independent placement, then connected.
pub fn training_grid(rng: &mut Rng) -> Grid {
    let u = rng.next_f64();
    let mut acc = 0.0;
    let mut size = TRAINING_SIZES[TRAINING_SIZES.len() - 1].0;
    for &(s, p) in &TRAINING_SIZES {
        acc += p;
        if u < acc {
            size = s;
            break;
        }
    }
    let density = triangular(rng.next_f64(), TRAINING_DENSITY);
    let mut grid = Grid {
        height: size,
        width: size,
        blocked: vec![false; size * size],
    };
    place_obstacles(&mut grid, density, Placement::Independent, rng);
    connect_free_space(&mut grid);
    grid
}

/// Sorted cells of the largest free 4-connected region (ties: the region holding the
/// smallest cell); empty when the map has no free cell.
pub fn largest_component(grid: &Grid) -> Vec<Cell> {
    let (label, sizes) = components(grid);
    if sizes.is_empty() {
        return Vec::new();
    }
    let best =
        (0..sizes.len()).fold(0, |best, l| if sizes[l] > sizes[best] { l } else { best }) as u32;
    (0..grid.cells() as Cell)
        .filter(|&c| label[c as usize] == best)
        .collect()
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
    /// Random maps (DESIGN §2): `Exact` for evaluation; an `Independent` map too small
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
    Training { agents: usize },
    /// A fixed list, cycled (benchmark scenarios, exported suites).
    List(Arc<Vec<Instance>>),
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
    pub fn agents(&self) -> usize {
        match self {
            InstanceSource::Random { agents, .. }
            | InstanceSource::Training { agents }
            | InstanceSource::OnMap { agents, .. } => *agents,
            InstanceSource::List(list) => list.first().map_or(0, Instance::agents),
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
            InstanceSource::Training { agents } => {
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
            InstanceSource::Training { agents } => {
                draw(&mut rng, *agents, true, |rng| Ok(training_grid(rng)))?
            }
            InstanceSource::OnMap {
                grid,
                agents,
                count,
                seed,
            } => return on_map_instance(grid, *agents, *seed, index % count),
            InstanceSource::List(list) => {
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
    "expected random:HxW:DENSITY, random-independent:HxW:DENSITY, training or a .map file";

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
    let source = if spec == "training" {
        InstanceSource::Training { agents }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn is_connected(g: &Grid) -> bool {
        largest_component(g).len() == g.free_cells()
    }

    fn blocked_count(g: &Grid) -> usize {
        g.cells() - g.free_cells()
    }

    #[test]
    fn exact_placement_count() {
        for seed in 0..50 {
            let mut rng = Rng::from_keys(&[seed]);
            let mut g = Grid::new(20, 30).unwrap();
            place_obstacles(&mut g, 0.27, Placement::Exact, &mut rng);
            assert_eq!(blocked_count(&g), (0.27f64 * 600.0).round() as usize);
            let before = g.clone();
            connect_free_space(&mut g);
            assert!(is_connected(&g));
            // clearing only removes obstacles
            assert!(g.blocked.iter().zip(&before.blocked).all(|(a, b)| !a || *b));
            if is_connected(&before) {
                assert_eq!(g, before);
            }
        }
        let mut rng = Rng::from_keys(&[1]);
        let g = random_grid(12, 9, 0.0, Placement::Exact, &mut rng).unwrap();
        assert_eq!(blocked_count(&g), 0);
    }

    #[test]
    fn random_grids_are_connected() {
        for seed in 0..200u64 {
            let density = 0.1 + 0.4 * (seed % 5) as f64 / 4.0;
            let placement = if seed % 2 == 0 {
                Placement::Exact
            } else {
                Placement::Independent
            };
            let mut rng = Rng::stream(seed, 0, Stream::Instance);
            let g = random_grid(24, 31, density, placement, &mut rng).unwrap();
            assert!(is_connected(&g), "seed {seed} density {density}");
            if placement == Placement::Exact {
                // reported density: never above the rounded request, and clearing takes few
                let k = (density * g.cells() as f64).round() as usize;
                assert!(blocked_count(&g) <= k);
                assert!(g.density() > density - 0.15, "{} vs {density}", g.density());
            }
        }
    }

    #[test]
    fn density_after_clearing_is_close() {
        let mut total = 0.0;
        for seed in 0..20 {
            let mut rng = Rng::from_keys(&[seed]);
            total += random_grid(40, 40, 0.3, Placement::Exact, &mut rng)
                .unwrap()
                .density();
        }
        let mean = total / 20.0;
        assert!(mean > 0.28 && mean <= 0.3, "{mean}");
    }

    #[test]
    fn connect_clears_few() {
        // two rooms split by a wall two cells thick: one gap of two cells
        let mut g = Grid::from_ascii("..@@..\n..@@..\n..@@..\n").unwrap();
        connect_free_space(&mut g);
        assert!(is_connected(&g));
        assert_eq!(blocked_count(&g), 4);
        // three pockets behind a wall: one cleared cell each
        let mut g = Grid::from_ascii(".....\n@@@@@\n.@.@.\n").unwrap();
        connect_free_space(&mut g);
        assert!(is_connected(&g));
        assert_eq!(blocked_count(&g), 4);
        // a pocket behind a pocket: the far one's path stops at the near one
        let mut g = Grid::from_ascii(".\n@\n.\n@\n.\n").unwrap();
        connect_free_space(&mut g);
        assert_eq!(g.free_cells(), 5);
        // nothing free: the centre
        let mut g = Grid::from_ascii("@@@\n@@@\n").unwrap();
        connect_free_space(&mut g);
        assert_eq!(g.free_cells(), 1);
        assert!(g.is_free(g.cell(1, 1)));
    }

    #[test]
    fn density_is_checked() {
        let mut rng = Rng::from_keys(&[0]);
        for d in [-0.1, 1.0, f64::NAN, f64::INFINITY] {
            let e = random_grid(5, 5, d, Placement::Exact, &mut rng).unwrap_err();
            assert!(e.to_string().contains("density"), "{e}");
        }
    }

    #[test]
    fn largest_component_ties_and_sorting() {
        let g = Grid::from_ascii("..@..\n@@@@@\n...@.\n").unwrap();
        assert_eq!(largest_component(&g), vec![10, 11, 12]);
        let g = Grid::from_ascii(".@.\n").unwrap();
        assert_eq!(largest_component(&g), vec![0]);
    }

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
    fn training_distribution() {
        let mut counts = [0usize; 3];
        let mut density = 0.0;
        for i in 0..2000 {
            let mut rng = Rng::stream(5, i, Stream::Instance);
            let g = training_grid(&mut rng);
            assert_eq!(g.height, g.width);
            assert!(is_connected(&g));
            density += g.density();
            counts[TRAINING_SIZES.iter().position(|s| s.0 == g.height).unwrap()] += 1;
        }
        assert!((900..1100).contains(&counts[0]), "{counts:?}");
        assert!((420..580).contains(&counts[1]), "{counts:?}");
        assert!((420..580).contains(&counts[2]), "{counts:?}");
        // triangular mean (0 + 0.33 + 0.5) / 3 = 0.277, a little less after clearing
        let mean = density / 2000.0;
        assert!(mean > 0.22 && mean < 0.28, "{mean}");
    }

    #[test]
    fn triangular_inverse_cdf() {
        let t = TRAINING_DENSITY;
        assert_eq!(triangular(0.0, t), 0.0);
        assert!((triangular(0.33 / 0.5, t) - 0.33).abs() < 1e-12);
        assert!((triangular(1.0, t) - 0.5).abs() < 1e-12);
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
