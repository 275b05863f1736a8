//! LaCAM's search space: high-level nodes in flat arenas (configuration, priorities,
//! order), the explored set keyed by configuration hash, and the low-level constraint
//! tree of each node, grown lazily as a queue per node.

use super::Lacam;
use crate::grid::{Cell, Grid, NONE, NUM_ACTIONS};
use crate::pibt::priority_order;
use crate::rng::Rng;
use std::hash::Hasher;

/// A low-level node: "the next agent goes to `cell`" on top of the constraints of
/// `parent` (NONE: the root, no constraint). A constraint at depth d, counted along its
/// parents, constrains agent `order[d - 1]` of its high-level node; neither the agent
/// nor the depth is stored, since the constraint tree is most of a search's memory.
#[derive(Debug, Clone, Copy)]
pub(super) struct Constraint {
    pub(super) parent: u32,
    pub(super) cell: Cell,
    /// Next constraint in the owning high-level node's queue.
    next: u32,
}

/// The explored set's keys are configuration hashes already; hash them no further.
#[derive(Default)]
pub(super) struct IdHasher(u64);

impl Hasher for IdHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 << 8) | b as u64;
        }
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = x;
    }
}

pub(super) fn config_hash(q: &[Cell]) -> u64 {
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    for &c in q {
        h = (h.rotate_left(5) ^ c as u64).wrapping_mul(0x517C_C1B7_2722_0A95);
    }
    // Final avalanche so the low bits the map uses depend on every cell.
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^ (h >> 33)
}

impl std::fmt::Debug for IdHasher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "IdHasher")
    }
}

impl Lacam {
    pub(super) fn clear(&mut self, n: usize) {
        self.n = n;
        self.configs.clear();
        self.priority.clear();
        self.order.clear();
        self.parent.clear();
        self.head.clear();
        self.tail.clear();
        self.same_hash.clear();
        self.constraints.clear();
        self.explored.clear();
        self.open.clear();
        self.first_steps = 0;
        self.found = super::refine::Found::default();
        self.refiner_rng = None;
        self.reload_refiner = false;
        self.g.clear();
        self.h.clear();
        self.adj_head.clear();
        self.edges.clear();
    }

    /// A new node for configuration `q` with priorities in `prio_scratch`, registered in
    /// the explored set, with the root constraint queued.
    pub(super) fn push_node(&mut self, q: &[Cell], parent: u32) -> u32 {
        let h = config_hash(q);
        self.configs.extend_from_slice(q);
        self.finish_node(parent, h)
    }

    pub(super) fn push_node_from_cand(&mut self, parent: u32, h: u64) -> u32 {
        self.configs.extend_from_slice(&self.cand);
        self.finish_node(parent, h)
    }

    pub(super) fn finish_node(&mut self, parent: u32, h: u64) -> u32 {
        let id = self.parent.len() as u32;
        self.priority.extend_from_slice(&self.prio_scratch);
        priority_order(&self.prio_scratch, &mut self.order_scratch);
        self.order.extend_from_slice(&self.order_scratch);
        self.parent.push(parent);
        let root = self.constraints.len() as u32;
        self.constraints.push(Constraint {
            parent: NONE,
            cell: NONE,
            next: NONE,
        });
        self.head.push(root);
        self.tail.push(root);
        let prev = self.explored.insert(h, id).unwrap_or(NONE);
        self.same_hash.push(prev);
        id
    }

    pub(super) fn pop_constraint(&mut self, node: u32) -> Option<u32> {
        let c = self.head[node as usize];
        if c == NONE {
            return None;
        }
        let next = self.constraints[c as usize].next;
        self.head[node as usize] = next;
        if next == NONE {
            self.tail[node as usize] = NONE;
        }
        Some(c)
    }

    /// Constraints on the way from `c` to its root (0: the root).
    pub(super) fn constraint_depth(&self, c: u32) -> usize {
        let mut depth = 0;
        let mut k = self.constraints[c as usize].parent;
        while k != NONE {
            depth += 1;
            k = self.constraints[k as usize].parent;
        }
        depth
    }

    /// Queue the children of constraint `c` (at `depth`): the next agent in the node's
    /// order, in each of its cells, tried in random order.
    pub(super) fn expand_constraint(
        &mut self,
        grid: &Grid,
        node: u32,
        c: u32,
        depth: usize,
        rng: &mut Rng,
    ) {
        let n = self.n;
        if depth >= n {
            return;
        }
        let base = node as usize * n;
        let i = self.order[base + depth];
        let from = self.configs[base + i as usize];
        let mut cells = [NONE; NUM_ACTIONS];
        let mut len = 0;
        for a in 0..NUM_ACTIONS {
            if let Some(v) = grid.step(from, a) {
                cells[len] = v;
                len += 1;
            }
        }
        rng.shuffle(&mut cells[..len]);
        for &v in &cells[..len] {
            let id = self.constraints.len() as u32;
            self.constraints.push(Constraint {
                parent: c,
                cell: v,
                next: NONE,
            });
            let t = self.tail[node as usize];
            if t == NONE {
                self.head[node as usize] = id;
            } else {
                self.constraints[t as usize].next = id;
            }
            self.tail[node as usize] = id;
        }
    }

    /// The generated configuration's hash and the node that already holds it, if any.
    pub(super) fn lookup(&self) -> (u64, Option<u32>) {
        let q = &self.cand;
        let h = config_hash(q);
        let n = self.n;
        let mut k = self.explored.get(&h).copied().unwrap_or(NONE);
        while k != NONE {
            if &self.configs[k as usize * n..(k as usize + 1) * n] == q.as_slice() {
                return (h, Some(k));
            }
            k = self.same_hash[k as usize];
        }
        (h, None)
    }

    pub(super) fn write_plan(&mut self, goal_node: u32) {
        let n = self.n;
        let mut chain = Vec::new();
        let mut k = goal_node;
        while k != NONE {
            chain.push(k);
            k = self.parent[k as usize];
        }
        self.plan.clear();
        for &k in chain.iter().rev() {
            self.plan
                .extend_from_slice(&self.configs[k as usize * n..(k as usize + 1) * n]);
        }
    }
}
