//! Map generation: random maps with one connected free region (evaluation maps with an
//! exact obstacle count, training maps with independent obstacles) and the component
//! analysis behind them (docs/design.md, conventions, "Training instances", "Random evaluation maps").
//! Every map is a pure function of the rng it is given.

use std::collections::VecDeque;

use crate::error::{Error, Result};
use crate::grid::{Cell, Grid, NONE};
use crate::rng::Rng;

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
pub(crate) fn components(grid: &Grid) -> (Vec<u32>, Vec<usize>) {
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
            for n in neighbours(grid, c) {
                if n != NONE && !grid.blocked[n as usize] && label[n as usize] == NONE {
                    label[n as usize] = l;
                    stack.push(n);
                }
            }
        }
        sizes.push(size);
    }
    (label, sizes)
}

/// The 4 neighbours of `cell` in action order (up, down, left, right), free or not;
/// NONE off the map. Plain arithmetic: these loops run at every reset of a random map.
#[inline(always)]
fn neighbours(grid: &Grid, cell: Cell) -> [Cell; 4] {
    let w = grid.width as u32;
    let (r, c) = (cell / w, cell % w);
    [
        if r > 0 { cell - w } else { NONE },
        if (r as usize) + 1 < grid.height {
            cell + w
        } else {
            NONE
        },
        if c > 0 { cell - 1 } else { NONE },
        if c + 1 < w { cell + 1 } else { NONE },
    ]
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
            if nb == NONE {
                continue;
            }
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

/// Densities a random map can be asked for: finite, in [0, 1).
pub fn check_density(density: f64) -> Result<()> {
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

/// Training world sizes and their probabilities (docs/design.md, conventions, as SCRIMP).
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Stream;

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
}
