//! PNSE tie-breaking for the PIBT shields: priorities as in PIBT (Okumura et al.,
//! "Priority Inheritance with Backtracking for Iterative Multi-agent Path Finding",
//! AIJ 2022), ties between agents of equal waiting time broken by PNSE's winner scores.

use crate::grid::NUM_ACTIONS;
use crate::negotiate::{Negotiation, MAX_SET};
use crate::nets::pnse::{Member, PnseScratch};
use crate::nets::Pnse;
use crate::obs::{field, VEC_LEN};
use crate::state::View;

/// PNSE tie-breaking for the PIBT shields: priorities as in PIBT, ties broken by PNSE
/// scores. A shield never forms conflict sets itself, so
/// each timestep the sets that the agents' most likely intentions (argmax p_i over the
/// executable moves, the top of the sorted shield's candidate lists) would form in a
/// first negotiation round (eq. B1, the negotiation's own code) are scored by PNSE as
/// the negotiation scores a set (same member features). Within each set, the members'
/// tie-break fractions (the fraction of the PIBT priority, [0, 0.5] from the initial
/// distance) are dealt out again in the order of PNSE's scores: the likeliest winner
/// takes the highest fraction of the set, the next the second, and so on (an agent in
/// two sets: the sets in turn). The integer part (timesteps since the goal) is PIBT's
/// and every other agent keeps its fraction, so PNSE only decides the order among
/// agents of equal waiting time that want one cell (or each other's cells), and the
/// fractions are for this timestep only (the priorities kept across timesteps are not
/// changed).
///
/// The other design measured (docs/results.md): members' fractions 0.5 + 0.49 q (q the
/// softmax of the set's scores), above every distance fraction, so contested agents go
/// before all others of equal waiting time. It moved the distance order more and had
/// the worse EL/LB of the two.
///
/// No stream is drawn (the same seed gives the same run at any thread count) and the
/// buffers are reused.
#[derive(Debug, Clone, Default)]
pub struct PnseTies {
    neg: Negotiation,
    intentions: Vec<u8>,
    pnse: PnseScratch,
    /// Per agent: this timestep's tie-break fraction, or a negative value for an agent
    /// in no conflict set (it keeps its priority).
    pub ties: Vec<f32>,
}

impl PnseTies {
    /// This timestep's tie-break fractions from p_i (5 per agent), c_i (`hidden`, `l` per
    /// agent), v_i (`vec`, [`VEC_LEN`] per agent: PNSE reads the distance) and the PIBT
    /// priorities (`priority`, whose fractions are dealt out again).
    #[allow(clippy::too_many_arguments)]
    pub fn compute(
        &mut self,
        pnse: &Pnse,
        view: &View,
        probs: &[f32],
        hidden: &[f32],
        l: usize,
        vec: &[f32],
        priority: &[f32],
    ) -> &[f32] {
        let n = view.pos.len();
        debug_assert_eq!(priority.len(), n);
        self.intentions.clear();
        self.intentions.extend((0..n).map(|i| {
            let p = &probs[i * NUM_ACTIONS..(i + 1) * NUM_ACTIONS];
            let mut best = 0;
            for a in 1..NUM_ACTIONS {
                if view.grid.step(view.pos[i], a).is_some() && p[a] > p[best] {
                    best = a;
                }
            }
            best as u8
        }));
        self.ties.clear();
        self.ties.resize(n, -1.0);
        let Self {
            neg,
            intentions,
            pnse: scratch,
            ties,
        } = self;
        for set in neg.first_round_sets(view, intentions) {
            let ms = set.members();
            let len = ms.len();
            let mut members = [Member {
                hidden: &[],
                intention: 0,
                dist: 0.0,
            }; MAX_SET];
            let mut frac = [0f32; MAX_SET];
            for (j, &m) in ms.iter().enumerate() {
                let m = m as usize;
                members[j] = Member {
                    hidden: &hidden[m * l..(m + 1) * l],
                    intention: intentions[m],
                    dist: vec[m * VEC_LEN + field::GOAL_BFS],
                };
                frac[j] = if ties[m] >= 0.0 {
                    ties[m]
                } else {
                    priority[m].fract()
                };
            }
            let mut scores = [0f32; MAX_SET];
            pnse.scores_with(scratch, &members[..len], set.kind, &mut scores);
            // Highest fraction to the highest score; equal scores by member order (ids
            // ascend), so the result is a function of the scores alone.
            frac[..len].sort_by(|a, b| b.total_cmp(a));
            let mut rank: [usize; MAX_SET] = std::array::from_fn(|j| j);
            rank[..len].sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
            for (&j, &f) in rank[..len].iter().zip(&frac[..len]) {
                ties[ms[j] as usize] = f;
            }
        }
        &self.ties
    }
}

/// PNSE tie-breaking of the PIBT shields' priorities, with a hand-built PNSE.
#[cfg(test)]
mod tie_tests {
    use std::collections::HashMap;
    use std::sync::Arc;

    use super::*;
    use crate::grid::{Cell, Grid};
    use crate::instance::Instance;
    use crate::nets::{Weights, MEMBER_FEATURES};
    use crate::pibt::Pibt;
    use crate::rng::Rng;
    use crate::shield::{ProbOrder, Sampling, ShieldTies};
    use crate::state::State;

    /// A PNSE of width 1 whose score of a member is tanh(relu(c_i[0])): the member with
    /// the larger first hidden unit is the likelier winner.
    fn first_unit_pnse(hd: usize) -> Pnse {
        let mut t: HashMap<String, (Vec<usize>, Vec<f32>)> = HashMap::new();
        let inp = hd + MEMBER_FEATURES;
        let mut enc0 = vec![0.0; inp];
        enc0[0] = 1.0;
        t.insert("encode.0.weight".into(), (vec![1, inp], enc0));
        t.insert("encode.0.bias".into(), (vec![1], vec![0.0]));
        t.insert("encode.2.weight".into(), (vec![1, 1], vec![1.0]));
        t.insert("encode.2.bias".into(), (vec![1], vec![0.0]));
        t.insert("w_member.weight".into(), (vec![1, 1], vec![1.0]));
        t.insert("w_glimpse.weight".into(), (vec![1, 1], vec![0.0]));
        t.insert("w_glimpse.bias".into(), (vec![1], vec![0.0]));
        t.insert("v.weight".into(), (vec![1, 1], vec![1.0]));
        let cfg = serde_json::json!({"hidden_dim": hd, "width": 1});
        Pnse::from_weights(&Weights::from_tensors("hand-built", "pnse", cfg, t)).unwrap()
    }

    /// Agent 0 (3 from its goal) and agent 1 (2 from its goal) both want the centre of a
    /// 3x4 room; agent 2 stands apart. Their PIBT priorities tie in the integer part
    /// (timesteps since the goal: 0), and the distance fractions put agent 0 first.
    /// Returns who takes the centre, with the distance ties or with PNSE's, agent k's
    /// first hidden unit being `units[k]`; and the tie-break fractions used.
    fn who_takes_the_centre(units: Option<[f32; 3]>) -> (usize, Vec<f32>) {
        let g = Arc::new(Grid::from_ascii("....\n....\n....\n").unwrap());
        let centre = g.cell(1, 1);
        let inst = Instance {
            grid: g.clone(),
            starts: vec![g.cell(1, 0), g.cell(0, 1), g.cell(0, 3)],
            goals: vec![g.cell(1, 3), g.cell(2, 1), g.cell(2, 3)],
        };
        let state = State::new(inst);
        let n = 3;
        // Everyone's p_i: the move toward the goal (agent 0 right, 1 down, 2 down).
        let mut probs = vec![0.05f32; n * NUM_ACTIONS];
        for (i, a) in [4usize, 2, 2].into_iter().enumerate() {
            probs[i * NUM_ACTIONS + a] = 0.8;
        }
        let mut pibt = Pibt::default();
        pibt.swap = true;
        pibt.reset(&state.dist, &state.pos);
        let frac: Vec<f32> = pibt.priority.iter().map(|p| p.fract()).collect();
        assert!(frac[0] > frac[1], "{frac:?}");
        let mut tie = PnseTies::default();
        let hd = 2;
        let ties = units.map(|u| {
            let hidden: Vec<f32> = (0..n * hd)
                .map(|k| if k % hd == 0 { u[k / hd] } else { 0.0 })
                .collect();
            let vec = vec![0.0; n * VEC_LEN];
            let pnse = first_unit_pnse(hd);
            let view = state.view(3);
            tie.compute(&pnse, &view, &probs, &hidden, hd, &vec, &pibt.priority)
                .to_vec()
        });
        let mut rng = Rng::from_keys(&[3]);
        let mut order = ProbOrder {
            grid: &state.grid,
            dist: &state.dist,
            probs: &probs,
            sampling: Sampling::Never,
            rng: &mut rng,
            guides: None,
        };
        let before = pibt.priority.clone();
        let mut act = vec![0u8; n];
        let v = state.view(3);
        pibt.plan_with_ties(
            v.grid,
            v.pos,
            v.goals,
            v.occ,
            v.dist,
            &mut order,
            ties.as_deref(),
            &mut act,
        );
        // The tie-break is this timestep's only: the priorities kept are PIBT's.
        for (b, a) in before.iter().zip(&pibt.priority) {
            assert_eq!(*a, b + 1.0);
        }
        let next: Vec<Cell> = (0..n)
            .map(|i| g.step(state.pos[i], act[i] as usize).unwrap())
            .collect();
        let who = (0..n).filter(|&i| next[i] == centre).collect::<Vec<_>>();
        assert_eq!(who.len(), 1, "{next:?}");
        (who[0], ties.unwrap_or_default())
    }

    #[test]
    fn pnse_scores_decide_who_of_two_tied_agents_goes_first() {
        let (who, _) = who_takes_the_centre(None);
        assert_eq!(who, 0, "the distance fraction puts the farther agent first");
        // PNSE prefers agent 1: it takes agent 0's (higher) fraction and the centre.
        let (who, ties) = who_takes_the_centre(Some([0.1, 2.0, 5.0]));
        assert_eq!(who, 1, "{ties:?}");
        // PNSE prefers agent 0: the distance order's choice, now PNSE's.
        let (who, kept) = who_takes_the_centre(Some([2.0, 0.1, 0.0]));
        assert_eq!(who, 0, "{kept:?}");
        // The two members' fractions are exchanged; agent 2 is in no conflict set.
        assert_eq!((ties[0], ties[1]), (kept[1], kept[0]));
        assert!(kept[0] > kept[1], "{kept:?}");
        assert!(ties[2] < 0.0 && kept[2] < 0.0, "{ties:?} {kept:?}");
    }

    #[test]
    fn an_unknown_tie_break_names_the_choices() {
        let err = ShieldTies::parse("random").unwrap_err().to_string();
        assert!(err.contains("distance or pnse"), "{err}");
    }
}
