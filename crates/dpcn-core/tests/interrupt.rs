//! An interruption (`interrupt::request`, Ctrl-C in the CLI) ends a running LaCAM search
//! within a fraction of a second, refining or not, whatever its budget. Its own test
//! binary: the flag is process-wide and would stop the searches of other tests.

use std::time::{Duration, Instant};

use dpcn_core::dist::DistTable;
use dpcn_core::instance::random_agents;
use dpcn_core::interrupt;
use dpcn_core::lacam::{Budget, Lacam, Options};
use dpcn_core::mapgen::{random_grid, Placement};
use dpcn_core::rng::Rng;

#[test]
fn an_interruption_ends_a_long_search_at_once() {
    let mut rng = Rng::from_keys(&[48]);
    let g = random_grid(48, 48, 0.2, Placement::Exact, &mut rng).unwrap();
    let (starts, goals) = random_agents(&g, 400, &mut rng).unwrap();
    let mut d = DistTable::default();
    d.rebuild(&g, &goals);
    // A budget that would keep the search (refining, then iterative refinement) busy for
    // ten minutes.
    let budget = Budget {
        max_nodes: 0,
        max_seconds: 600.0,
    };
    for refine in [true, false] {
        let mut l = Lacam::default();
        l.options = Options {
            refine,
            ..Options::default()
        };
        let asked = std::thread::spawn(|| {
            std::thread::sleep(Duration::from_millis(300));
            interrupt::request();
            Instant::now()
        });
        let out = l.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[1]), budget);
        let ended = Instant::now();
        let asked = asked.join().unwrap();
        assert!(interrupt::clear());
        let late = ended.saturating_duration_since(asked).as_secs_f64();
        eprintln!("refine {refine}: {out:?}, ended {late:.3} s after the request");
        // Without refinement the search may have ended, solved, before the request.
        if refine || ended > asked {
            assert!(late < 0.5, "ended {late} s after the request");
        }
        assert!(out.seconds < 60.0, "{out:?}");
    }
    assert!(!interrupt::requested());
}
