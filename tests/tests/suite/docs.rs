//! Every command example of the README and the guides, run against the real binaries and
//! compared with what the page shows (`lashless_tests::docs`: run-dependent numbers and
//! values masked). A new example fails `every_example_is_checked_here` until a test here
//! runs it.

use lashless_tests::docs::{Example, PAGES, check, examples};

/// Each checked example: its page and its first command.
const CHECKED: [(&str, &str); 7] = [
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
    // Alone: a stall at start-up would fail a slot over, and the page shows none.
    let _turn = lashless_tests::realtime();
    run_example(1, "doc-operating");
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
