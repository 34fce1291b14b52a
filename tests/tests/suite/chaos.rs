//! The chaos soak's first round: one seeded fault of each kind on the realtime loop with
//! standbys, checked from the plant's side (docs/operating.md reports a 10-minute run of
//! `cargo bench -p lashless-tests --bench chaos`). The seed is printed;
//! LASHLESS_CHAOS_SEED repeats a run, LASHLESS_CHAOS_S adds random faults after it.

use lashless_tests::chaos::{Options, soak};

#[test]
fn one_fault_of_each_kind_leaves_no_violation() {
    let opts = Options::from_env(0.0);
    println!("chaos soak: seed {}", opts.seed);
    let _machine = lashless_tests::realtime();
    let report = soak(opts);
    println!("{report}");
    assert_eq!(report.rows.len(), 11, "not every kind of fault was injected:\n{report}");
    assert!(report.rows.values().all(|r| r.injected >= 1), "{report}");
    assert!(report.violations.is_empty(), "{report}");
}
