//! The integration suite, one test binary: the real binaries in isolated namespaces,
//! grouped by concern. One binary links the harness once (each `tests/*.rs` would link
//! it again) and lets the offline and lockstep tests run beside each other; the tests
//! whose loops need the machine take turns: alone (`lashless_tests::realtime`) when they
//! judge timing, side by side (`lashless_tests::beside`) when no deadline can change
//! their verdict.

mod chaos;
mod cli;
mod docs;
mod driver;
mod frequency;
mod gap;
mod heap;
mod identify;
mod live;
mod manifests;
mod misses;
mod monitors;
mod process_set;
mod python_client;
mod remote;
mod sensing;
mod threads;
mod waiter;
