//! Structured training maps: rooms with doors, mazes, warehouse shelving and
//! open maps cut by walls with chokepoints. The paper trains on random worlds only; the
//! maps where dpcn lags (room-32-32-4, dense corridors) are structured, so the training
//! distribution needs such maps too. These generators never reproduce the evaluation
//! maps (the MovingAI benchmark maps are read from files, not generated), so training on
//! them keeps generalization the claim.
//!
//! Every map ends with `connect_free_space`, so all free cells form one 4-connected
//! region, and every map is a pure function of its generator stream.

use crate::error::{Error, Result};
use crate::grid::Grid;
use crate::mapgen::connect_free_space;
use crate::rng::Rng;

/// The structured map families.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    /// A lattice of rectangular rooms; neighbouring rooms joined by doors 1-3 wide along
    /// a random spanning tree, plus some extra doors so that rooms form loops.
    Rooms,
    /// A maze of corridors 1-2 wide (randomized depth-first carving, some walls removed).
    Maze,
    /// Rows of shelves 1-2 deep with aisles 1-2 wide and cross aisles, a free border.
    Warehouse,
    /// An open map with sparse obstacles, split by 1-3 walls each pierced by 1-3 narrow gaps.
    Chokepoints,
}

impl Family {
    pub const ALL: [Family; 4] = [
        Family::Rooms,
        Family::Maze,
        Family::Warehouse,
        Family::Chokepoints,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Family::Rooms => "rooms",
            Family::Maze => "maze",
            Family::Warehouse => "warehouse",
            Family::Chokepoints => "chokepoints",
        }
    }

    pub fn parse(s: &str) -> Result<Family> {
        Family::ALL
            .iter()
            .copied()
            .find(|f| f.name() == s)
            .ok_or_else(|| {
                Error::config(
                    "map family",
                    s,
                    "expected one of rooms, maze, warehouse, chokepoints",
                )
            })
    }
}

/// Smallest side a structured map can have (a room of 3 plus walls, a maze of 2 cells).
pub const MIN_SIDE: usize = 8;
/// Training sizes: each side uniform on [TRAINING_MIN_SIDE, TRAINING_MAX_SIDE].
pub const TRAINING_MIN_SIDE: usize = 10;
pub const TRAINING_MAX_SIDE: usize = 64;

/// Uniform integer on [lo, hi].
fn uniform(rng: &mut Rng, lo: usize, hi: usize) -> usize {
    lo + rng.below((hi - lo + 1) as u64) as usize
}

fn fill_rect(g: &mut Grid, r0: usize, c0: usize, r1: usize, c1: usize, blocked: bool) {
    for r in r0..r1.min(g.height) {
        for c in c0..c1.min(g.width) {
            g.blocked[r * g.width + c] = blocked;
        }
    }
}

/// A structured map of `family`, `height` x `width` cells, connected.
pub fn structured_grid(family: Family, height: usize, width: usize, rng: &mut Rng) -> Result<Grid> {
    if height < MIN_SIDE || width < MIN_SIDE {
        return Err(Error::config(
            "map size",
            format!("{height}x{width}"),
            format!("structured maps need both sides at least {MIN_SIDE}"),
        ));
    }
    let mut g = Grid::new(height, width)?;
    match family {
        Family::Rooms => rooms(&mut g, rng),
        Family::Maze => maze(&mut g, rng),
        Family::Warehouse => warehouse(&mut g, rng),
        Family::Chokepoints => chokepoints(&mut g, rng),
    }
    connect_free_space(&mut g);
    Ok(g)
}

/// A training map: family uniform, each side uniform on [10, 64].
pub fn training_structured_grid(rng: &mut Rng) -> Grid {
    let family = Family::ALL[rng.below(Family::ALL.len() as u64) as usize];
    let h = uniform(rng, TRAINING_MIN_SIDE, TRAINING_MAX_SIDE);
    let w = uniform(rng, TRAINING_MIN_SIDE, TRAINING_MAX_SIDE);
    structured_grid(family, h, w, rng).expect("training sizes are valid")
}

/// Sides of the small training maps: POGEMA's random and maze maps are 17-21 a side.
pub const SMALL_MIN_SIDE: usize = 17;
pub const SMALL_MAX_SIDE: usize = 21;

/// A small training map (`training-small`): half wall mazes (`wall_maze`), half random
/// obstacles at 10-30% on independent cells, each side uniform on [17, 21]. This is the
/// scale and kind of POGEMA's random and maze families, drawn from dpcn's own streams:
/// never one of its evaluation maps.
pub fn training_small_grid(rng: &mut Rng) -> Grid {
    let h = uniform(rng, SMALL_MIN_SIDE, SMALL_MAX_SIDE);
    let w = uniform(rng, SMALL_MIN_SIDE, SMALL_MAX_SIDE);
    if rng.below(2) == 0 {
        wall_maze(h, w, rng)
    } else {
        let mut g = Grid::new(h, w).expect("small sizes are valid");
        let density = 0.1 + 0.2 * rng.next_f64();
        for b in g.blocked.iter_mut() {
            *b = rng.next_f64() < density;
        }
        g
    }
}

/// A maze of wall segments grown on the even lattice, the generator of PRIMAL2
/// (Damani et al., RA-L 2021) that POGEMA's maze family uses: `seeds` walls start at
/// random lattice points and each grows up to `steps` segments of two cells, going
/// straight with probability `straight`, and a segment stops at a wall already there.
/// The parameters are drawn per map (wall share 0-1 of the lattice budget, 1-8 steps,
/// straight 0.75-0.85). An odd side keeps its last row or column of the lattice; the
/// free space may be split: agents go on its largest region.
pub fn wall_maze(height: usize, width: usize, rng: &mut Rng) -> Grid {
    // a working grid with a wall ring, cropped at the end; odd sides so lattice points
    // (even coordinates) sit on the ring and every second row and column
    let (hh, ww) = ((height / 2) * 2 + 3, (width / 2) * 2 + 3);
    let mut m = vec![false; hh * ww];
    for r in 0..hh {
        for c in 0..ww {
            m[r * ww + c] = r == 0 || c == 0 || r + 1 == hh || c + 1 == ww;
        }
    }
    let share = rng.next_f64();
    let steps = uniform(rng, 1, 8);
    let straight = 0.75 + 0.1 * rng.next_f64();
    let seeds = (hh as f64 * ww as f64 * share / steps as f64) as usize;
    for _ in 0..seeds {
        let mut r = 2 * rng.below((hh / 2) as u64) as usize;
        let mut c = 2 * rng.below((ww / 2) as u64) as usize;
        m[r * ww + c] = true;
        let mut dir: Option<(isize, isize)> = None;
        for _ in 0..steps {
            let mut next: [(usize, usize, f64); 4] = [(0, 0, 0.0); 4];
            let mut n = 0;
            for (dr, dc) in [(0isize, -2isize), (0, 2), (-2, 0), (2, 0)] {
                let (nr, nc) = (r as isize + dr, c as isize + dc);
                if nr < 0 || nc < 0 || nr as usize >= hh || nc as usize >= ww {
                    continue;
                }
                let weight = match dir {
                    Some(d) if d == (dr, dc) => straight,
                    Some(_) => 1.0 - straight,
                    None => 1.0,
                };
                next[n] = (nr as usize, nc as usize, weight);
                n += 1;
            }
            let total: f64 = next[..n].iter().map(|x| x.2).sum();
            let mut u = rng.next_f64() * total;
            let mut k = n - 1;
            for (i, x) in next[..n].iter().enumerate() {
                if u < x.2 {
                    k = i;
                    break;
                }
                u -= x.2;
            }
            let (nr, nc, _) = next[k];
            dir = Some((nr as isize - r as isize, nc as isize - c as isize));
            if !m[nr * ww + nc] {
                m[nr * ww + nc] = true;
                m[(nr + r) / 2 * ww + (nc + c) / 2] = true;
                r = nr;
                c = nc;
            }
        }
    }
    let mut g = Grid::new(hh - 2, ww - 2).expect("maze sizes are valid");
    for r in 0..g.height {
        for c in 0..g.width {
            g.blocked[r * g.width + c] = m[(r + 1) * ww + c + 1];
        }
    }
    g
}

fn rooms(g: &mut Grid, rng: &mut Rng) {
    let (h, w) = (g.height, g.width);
    // room interior side; walls are one cell thick on the lattice lines
    let side = uniform(rng, 3, 8.min((h.min(w) - 1) / 2).max(3));
    let pitch = side + 1;
    for r in 0..h {
        for c in 0..w {
            // no wall on the last row or column: it would only waste a line of the map
            if (r % pitch == side && r + 1 < h) || (c % pitch == side && c + 1 < w) {
                g.blocked[r * w + c] = true;
            }
        }
    }
    let rows = h.div_ceil(pitch);
    let cols = w.div_ceil(pitch);
    let room = |i: usize, j: usize| i * cols + j;
    // randomized DFS spanning tree over rooms, then extra doors for loops
    let mut seen = vec![false; rows * cols];
    let mut stack = vec![(0usize, 0usize)];
    seen[0] = true;
    let mut doors: Vec<(usize, usize, usize, usize)> = Vec::new();
    while let Some(&(i, j)) = stack.last() {
        let mut next = Vec::with_capacity(4);
        if i > 0 && !seen[room(i - 1, j)] {
            next.push((i - 1, j));
        }
        if i + 1 < rows && !seen[room(i + 1, j)] {
            next.push((i + 1, j));
        }
        if j > 0 && !seen[room(i, j - 1)] {
            next.push((i, j - 1));
        }
        if j + 1 < cols && !seen[room(i, j + 1)] {
            next.push((i, j + 1));
        }
        if next.is_empty() {
            stack.pop();
            continue;
        }
        let (ni, nj) = next[rng.below(next.len() as u64) as usize];
        seen[room(ni, nj)] = true;
        doors.push((i, j, ni, nj));
        stack.push((ni, nj));
    }
    for i in 0..rows {
        for j in 0..cols {
            if i + 1 < rows && rng.next_f64() < 0.3 {
                doors.push((i, j, i + 1, j));
            }
            if j + 1 < cols && rng.next_f64() < 0.3 {
                doors.push((i, j, i, j + 1));
            }
        }
    }
    for (i, j, ni, nj) in doors {
        let width = uniform(rng, 1, 3.min(side));
        let off = rng.below((side - width + 1) as u64) as usize;
        if ni != i {
            // door in the horizontal wall below room (i, j)
            let r = i.max(ni) * pitch - 1;
            let c0 = j * pitch + off;
            fill_rect(g, r, c0, r + 1, c0 + width, false);
        } else {
            let c = j.max(nj) * pitch - 1;
            let r0 = i * pitch + off;
            fill_rect(g, r0, c, r0 + width, c + 1, false);
        }
    }
}

fn maze(g: &mut Grid, rng: &mut Rng) {
    let (h, w) = (g.height, g.width);
    let corridor = uniform(rng, 1, 2);
    let pitch = corridor + 1;
    fill_rect(g, 0, 0, h, w, true);
    let rows = (h + 1) / pitch;
    let cols = (w + 1) / pitch;
    let open = |g: &mut Grid, i: usize, j: usize| {
        fill_rect(
            g,
            i * pitch,
            j * pitch,
            i * pitch + corridor,
            j * pitch + corridor,
            false,
        )
    };
    // the wall between coarse cells (i, j) and (ni, nj), carved as wide as the corridor
    let carve = |g: &mut Grid, i: usize, j: usize, ni: usize, nj: usize| {
        if ni != i {
            let r = i.max(ni) * pitch - 1;
            fill_rect(g, r, j * pitch, r + 1, j * pitch + corridor, false);
        } else {
            let c = j.max(nj) * pitch - 1;
            fill_rect(g, i * pitch, c, i * pitch + corridor, c + 1, false);
        }
    };
    let mut seen = vec![false; rows * cols];
    let start = (
        rng.below(rows as u64) as usize,
        rng.below(cols as u64) as usize,
    );
    seen[start.0 * cols + start.1] = true;
    open(g, start.0, start.1);
    let mut stack = vec![start];
    while let Some(&(i, j)) = stack.last() {
        let mut next = Vec::with_capacity(4);
        if i > 0 && !seen[(i - 1) * cols + j] {
            next.push((i - 1, j));
        }
        if i + 1 < rows && !seen[(i + 1) * cols + j] {
            next.push((i + 1, j));
        }
        if j > 0 && !seen[i * cols + j - 1] {
            next.push((i, j - 1));
        }
        if j + 1 < cols && !seen[i * cols + j + 1] {
            next.push((i, j + 1));
        }
        if next.is_empty() {
            stack.pop();
            continue;
        }
        let (ni, nj) = next[rng.below(next.len() as u64) as usize];
        seen[ni * cols + nj] = true;
        open(g, ni, nj);
        carve(g, i, j, ni, nj);
        stack.push((ni, nj));
    }
    // a perfect maze has one path between any two cells, which makes every corridor a
    // dead end for a team; removing a tenth of the walls adds the loops real maps have
    for i in 0..rows {
        for j in 0..cols {
            if i + 1 < rows && rng.next_f64() < 0.1 {
                carve(g, i, j, i + 1, j);
            }
            if j + 1 < cols && rng.next_f64() < 0.1 {
                carve(g, i, j, i, j + 1);
            }
        }
    }
}

fn warehouse(g: &mut Grid, rng: &mut Rng) {
    let (h, w) = (g.height, g.width);
    // small maps get a thin border so that at least one shelf fits (sides are >= 8)
    let border = uniform(rng, 1, ((h.min(w) - 4) / 4).clamp(1, 3));
    let depth = uniform(rng, 1, 2); // shelf rows per block
    let aisle = uniform(rng, 1, 2);
    let length = uniform(rng, 3, 8.min(w - 2 * border)); // shelf cells per block along a row
    let cross = uniform(rng, 1, 2); // cross-aisle width
    let mut r = border;
    while r + depth + border <= h {
        let mut c = border;
        while c + length + border <= w {
            fill_rect(g, r, c, r + depth, c + length, true);
            c += length + cross;
        }
        r += depth + aisle;
    }
}

fn chokepoints(g: &mut Grid, rng: &mut Rng) {
    let (h, w) = (g.height, g.width);
    let density = rng.next_f64() * 0.15;
    for b in g.blocked.iter_mut() {
        *b = rng.next_f64() < density;
    }
    let walls = uniform(rng, 1, 3);
    for _ in 0..walls {
        let vertical = rng.below(2) == 0;
        let (len, across) = if vertical { (h, w) } else { (w, h) };
        let at = uniform(rng, 2, across - 3);
        for k in 0..len {
            let cell = if vertical { k * w + at } else { at * w + k };
            g.blocked[cell] = true;
        }
        let gaps = uniform(rng, 1, 3);
        for _ in 0..gaps {
            let width = uniform(rng, 1, 2);
            let from = rng.below((len - width + 1) as u64) as usize;
            for k in from..from + width {
                let cell = if vertical { k * w + at } else { at * w + k };
                g.blocked[cell] = false;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapgen::largest_component;

    fn connected(g: &Grid) -> bool {
        largest_component(g).len() == g.free_cells()
    }

    #[test]
    fn every_family_is_connected_sized_and_structured() {
        for family in Family::ALL {
            for seed in 0..40u64 {
                let mut rng = Rng::from_keys(&[seed, 77]);
                let h = 10 + (seed as usize * 7) % 55;
                let w = 10 + (seed as usize * 13) % 55;
                let g = structured_grid(family, h, w, &mut rng).unwrap();
                assert_eq!((g.height, g.width), (h, w));
                assert!(
                    connected(&g),
                    "{} seed {seed} is not connected",
                    family.name()
                );
                let d = g.density();
                assert!(
                    (0.02..0.75).contains(&d),
                    "{} seed {seed}: density {d} is not a structured map",
                    family.name()
                );
                assert!(g.free_cells() >= h.min(w), "{} seed {seed}", family.name());
            }
        }
    }

    #[test]
    fn same_stream_same_map_and_streams_differ() {
        for family in Family::ALL {
            let a = structured_grid(family, 30, 41, &mut Rng::from_keys(&[5])).unwrap();
            let b = structured_grid(family, 30, 41, &mut Rng::from_keys(&[5])).unwrap();
            let c = structured_grid(family, 30, 41, &mut Rng::from_keys(&[6])).unwrap();
            assert_eq!(a, b);
            assert_ne!(a, c, "{}", family.name());
        }
    }

    #[test]
    fn rooms_have_walls_with_doors() {
        let g = structured_grid(Family::Rooms, 33, 33, &mut Rng::from_keys(&[3])).unwrap();
        // most cells of some full wall line are blocked, yet the map is connected
        let mut wall_rows = 0;
        for r in 0..g.height {
            let blocked = (0..g.width).filter(|&c| g.blocked[r * g.width + c]).count();
            if blocked * 2 > g.width {
                wall_rows += 1;
            }
        }
        assert!(wall_rows >= 2);
        assert!(connected(&g));
    }

    #[test]
    fn training_maps_cover_the_size_range_and_families() {
        let mut sides = Vec::new();
        for seed in 0..200u64 {
            let g = training_structured_grid(&mut Rng::from_keys(&[seed]));
            assert!((TRAINING_MIN_SIDE..=TRAINING_MAX_SIDE).contains(&g.height));
            assert!((TRAINING_MIN_SIDE..=TRAINING_MAX_SIDE).contains(&g.width));
            assert!(connected(&g));
            sides.push(g.height);
        }
        assert!(sides.iter().any(|&s| s < 20) && sides.iter().any(|&s| s > 54));
    }

    #[test]
    fn small_maps_have_pogemas_sizes_and_wall_shares() {
        let mut random_shares = Vec::new();
        for seed in 0..200u64 {
            let g = training_small_grid(&mut Rng::from_keys(&[seed, 9]));
            assert!((SMALL_MIN_SIDE..=SMALL_MAX_SIDE).contains(&g.height));
            assert!((SMALL_MIN_SIDE..=SMALL_MAX_SIDE).contains(&g.width));
            random_shares.push(g.density());
        }
        assert!(random_shares.iter().all(|&d| d < 0.7));
        let mut shares = Vec::new();
        for seed in 0..200u64 {
            let side = SMALL_MIN_SIDE + 2 * (seed as usize % 3);
            let g = wall_maze(side, side, &mut Rng::from_keys(&[seed, 10]));
            assert_eq!((g.height, g.width), (side, side));
            shares.push(g.density());
        }
        let mean = shares.iter().sum::<f64>() / shares.len() as f64;
        let max = shares.iter().cloned().fold(0.0, f64::max);
        // POGEMA's 128 maze maps: mean wall share 0.30, at most 0.41
        assert!((0.22..0.38).contains(&mean), "mean wall share {mean}");
        assert!(max < 0.5, "max wall share {max}");
    }

    #[test]
    fn wall_mazes_block_whole_segments_on_the_lattice() {
        let g = wall_maze(19, 19, &mut Rng::from_keys(&[4]));
        assert_eq!((g.height, g.width), (19, 19));
        // cropped lattice points sit at odd (row, column): every wall cell lies on an
        // odd row or an odd column, as segments join lattice points
        for r in 0..g.height {
            for c in 0..g.width {
                if g.blocked[r * g.width + c] {
                    assert!(r % 2 == 1 || c % 2 == 1, "wall at ({r}, {c})");
                }
            }
        }
        assert!(g.density() > 0.0 || wall_maze(19, 19, &mut Rng::from_keys(&[5])).density() > 0.0);
        assert_eq!(g, wall_maze(19, 19, &mut Rng::from_keys(&[4])));
    }

    #[test]
    fn bad_sizes_and_names_are_errors() {
        assert!(structured_grid(Family::Maze, 5, 40, &mut Rng::from_keys(&[1])).is_err());
        assert!(Family::parse("corridors").is_err());
        assert_eq!(Family::parse("maze").unwrap(), Family::Maze);
    }
}
