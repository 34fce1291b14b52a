//! The integration suite, one test binary: the real binaries in isolated namespaces,
//! grouped by concern. One binary links the harness once (each `tests/*.rs` would link
//! it again) and lets the offline and lockstep tests run beside each other; the tests
//! that need the machine's timing take their turn with `lashless_tests::realtime()`.

mod chaos;
mod cli;
mod driver;
mod frequency;
mod gap;
mod live;
mod manifests;
mod misses;
mod monitors;
mod process_set;
mod python_client;
mod remote;
mod sensing;
