//! Every command example of the README and the guides, run against the real binaries and
//! compared with what the page shows (`lashless_tests::docs`: run-dependent numbers and
//! values masked). A new example fails `every_example_is_checked_here` until a test here
//! runs it.

use lashless_tests::docs::{Example, PAGES, check, examples};

/// Each checked example: its page and its first command.
const CHECKED: [(&str, &str); 9] = [
    ("README.md", "scripts/launch.sh"),
    ("docs/operating.md", "scripts/launch.sh --standbys --duration 6 --namespace demo"),
    ("docs/monitoring.md", "scripts/launch.sh --duration 8 --namespace demo"),
    ("docs/results.md", "lashctl design"),
    ("docs/driver-guide.md", "plant-proc --namespace hw --clock realtime --duration 3"),
    ("docs/driver-guide.md", "plant-proc --namespace hw --clock realtime --rate 500 --duration 3"),
    (
        "docs/driver-guide.md",
        "scripts/launch.sh --clock lockstep --plant \"python3 drivers/python/plant.py\"",
    ),
    ("docs/commissioning.md", "plant-proc --namespace hw --scenario drive --duration 3"),
    ("docs/commissioning.md", "lashctl scenario --scenario drive --out out/drive.toml"),
];

fn example(i: usize) -> Example {
    let (page, first) = CHECKED[i];
    examples(page)
        .into_iter()
        .find(|e| e.steps[0].command == first)
        .unwrap_or_else(|| panic!("{page} has no example beginning `$ {first}`"))
}

fn run_example(i: usize, tag: &str) {
    let dir = lashless_tests::scratch(tag);
    if let Err(e) = check(&example(i), tag, &dir) {
        panic!("{e}");
    }
}

#[test]
fn every_example_is_checked_here() {
    let mut found: Vec<(String, String)> = Vec::new();
    for page in PAGES {
        for e in examples(page) {
            found.push((page.to_string(), e.steps[0].command.clone()));
        }
    }
    let checked: Vec<(String, String)> =
        CHECKED.iter().map(|(p, c)| (p.to_string(), c.to_string())).collect();
    assert_eq!(found, checked, "the examples of the pages and the ones checked here differ");
}

#[test]
fn the_readme_launch() {
    let _turn = lashless_tests::beside();
    run_example(0, "doc-readme");
}

#[test]
fn the_operating_guides_status_and_swaps() {
    // The page shows a loop that has not failed over. A failover (the busy machine made the
    // active miss two ticks in a row) puts the standby in charge, as it must, and every
    // line after differs from the page: that run says nothing about the page, and the
    // example runs again, up to three times. Any other difference fails at once.
    let _turn = lashless_tests::realtime();
    let mut failovers = Vec::new();
    for attempt in 0..3 {
        let tag = format!("doc-operating-{attempt}");
        match check(&example(1), &tag, &lashless_tests::scratch(&tag)) {
            Ok(()) => return,
            Err(e) if failed_over(&e) => failovers.push(e),
            Err(e) => panic!("{e}"),
        }
    }
    panic!("three runs failed over; the last:\n{}", failovers.pop().unwrap_or_default());
}

/// Whether a check's report shows a status line counting failovers.
fn failed_over(report: &str) -> bool {
    report
        .lines()
        .filter(|l| l.starts_with("namespace "))
        .any(|l| l.split(", ").any(|part| part.ends_with(" failovers") && !part.starts_with("0 ")))
}

#[test]
fn a_report_with_a_failover_is_told_from_one_without() {
    let with = "run:    contact  active contact-b\n--- it printed:\nnamespace demo: tick 991, \
                920.1 Hz, up 1.1 s, 14 deadline misses, 2 failovers, 0 swaps\n";
    assert!(failed_over(with));
    assert!(!failed_over(&with.replace("2 failovers", "0 failovers")));
    assert!(!failed_over("swapped contact: contact-a -> contact-b at tick 1420"));
}

#[test]
fn the_monitoring_guides_echoes() {
    lashless_tests::python::require_python_client();
    // Alone: the samples name the instances in charge, which a failover would change.
    let _turn = lashless_tests::realtime();
    run_example(2, "doc-monitoring");
}

#[test]
fn the_contact_controllers_design() {
    run_example(3, "doc-design");
}

#[test]
fn the_driver_guides_checks_of_plant_proc_at_1_khz_and_at_500_hz() {
    let _turn = lashless_tests::realtime();
    run_example(4, "doc-check");
    run_example(5, "doc-check-500");
}

#[test]
fn the_driver_guides_python_plant_in_the_loop() {
    lashless_tests::python::require_python_client();
    run_example(6, "doc-python-plant");
}

/// The commissioning path, check-driver → identify → tune → launch, against plant-proc
/// simulating the realistic drive in lockstep: deterministic, so the page's transcript is
/// this run's, numbers and all (masked only as every example is).
#[test]
fn the_commissioning_guides_check_identify_tune_and_launch() {
    run_example(7, "doc-commission");
}

#[test]
fn the_commissioning_guides_identify_of_the_python_driver() {
    lashless_tests::python::require_python_client();
    run_example(8, "doc-commission-py");
}
