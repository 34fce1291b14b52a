//! `cargo bench -p lashless-tests --bench chaos`: the chaos soak (`lashless_tests::chaos`)
//! for LASHLESS_CHAOS_S seconds (default 600) with the seed LASHLESS_CHAOS_SEED (default:
//! from the clock; printed first, so any run can be repeated), then its table. Exits 1
//! when a violation was found.

fn main() {
    let opts = lashless_tests::chaos::Options::from_env(600.0);
    println!(
        "chaos soak: seed {} for {} s on {}",
        opts.seed,
        opts.duration.as_secs_f64(),
        lashless_tests::machine()
    );
    let report = lashless_tests::chaos::soak(opts);
    print!("{report}");
    if !report.violations.is_empty() {
        std::process::exit(1);
    }
}
