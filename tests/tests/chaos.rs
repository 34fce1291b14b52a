//! The chaos soak for 60 s (docs/operating.md reports a 10-minute run of
//! `cargo bench -p lashless-tests --bench chaos`): seeded faults on the realtime loop
//! with standbys, checked from the plant's side. The seed is printed; LASHLESS_CHAOS_SEED
//! repeats a run, LASHLESS_CHAOS_S changes its length.

use lashless_tests::chaos::{Options, soak};

#[test]
fn sixty_seconds_of_seeded_faults_leave_no_violation() {
    let opts = Options::from_env(60.0);
    println!("chaos soak: seed {}", opts.seed);
    let _serial = lashless_tests::live_loop::Loop::serial();
    let report = soak(opts);
    println!("{report}");
    assert!(report.faults() >= 15, "only {} faults in 60 s:\n{report}", report.faults());
    assert!(report.violations.is_empty(), "{report}");
}
