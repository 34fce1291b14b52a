//! No heap allocation of Lashless's own per tick in the steady state of any loop process:
//! every loop binary counts its allocations (`lashless_process::alloc`) and logs, when
//! its run ends, those of its ticks from 1000 to the last but one, its own apart from
//! those inside iceoryx2's loans (one per sample sent, which no caller can avoid in
//! iceoryx2 0.10). The counts are read from the run's logs.

#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use lashless_tests::live_loop::Loop;
use lashless_tests::{bin_dir, code, namespace, root, run, scratch};

/// The steady-state line of `process`'s log: (own, first tick, last tick, transport's
/// allocations, its sends).
fn steady_state(dir: &Path, process: &str) -> (u64, u64, u64, u64, u64) {
    let log = std::fs::read_to_string(dir.join(format!("logs/{process}.log"))).unwrap();
    let line = log
        .lines()
        .find(|l| l.contains("steady state:"))
        .unwrap_or_else(|| panic!("{process} logged no steady state:\n{log}"));
    let numbers: Vec<u64> = line
        .split(|c: char| !c.is_ascii_digit())
        .filter(|w| !w.is_empty())
        .map(|w| w.parse().unwrap())
        .collect();
    // The line ends "N heap allocations of our own in ticks A..=B (M in the transport's
    // S sends)"; the log's timestamp comes first.
    let [own, from, to, transport, sends] = numbers[numbers.len() - 5..] else { unreachable!() };
    (own, from, to, transport, sends)
}

/// Every one of `processes` counted a steady state of at least `ticks` ticks without an
/// allocation of its own, the transport's at most one a sample sent, and sent a sample
/// for at least half of them, so that the count covers the sends: a standby on a busy
/// machine finds older cycles overwritten (one sent 2572 in 2996 ticks beside the suite).
fn assert_allocation_free(dir: &Path, processes: &[&str], ticks: u64) {
    for &process in processes {
        let (own, from, to, transport, sends) = steady_state(dir, process);
        let counted = to - from;
        assert!(counted >= ticks, "{process}: a steady state of {counted} ticks");
        assert_eq!(own, 0, "{process}: {own} allocations of its own in ticks {from}..={to}");
        assert!(transport <= sends, "{process}: {transport} allocations in {sends} sends");
        assert!(sends * 2 >= counted, "{process}: {sends} sends in {counted} ticks");
    }
}

/// The processes of a four-hop loop with standbys.
const FOUR_HOPS: [&str; 7] =
    ["plant", "reference", "supervisor", "contact-a", "backlash-a", "contact-b", "backlash-b"];

#[test]
fn in_lockstep_no_loop_process_allocates_per_tick_in_steady_state() {
    let (ns, dir) = (namespace("heap-lockstep"), scratch("heap-lockstep"));
    let out = run(
        "launch.sh",
        Command::new(root().join("scripts/launch.sh"))
            .args(["--clock", "lockstep", "--duration", "4", "--standbys", "--namespace", &ns])
            .arg("--out")
            .arg(&dir)
            .env("LASHLESS_BIN_DIR", bin_dir()),
        Duration::from_secs(120),
    );
    assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stderr));
    assert_allocation_free(&dir, &FOUR_HOPS, 2900);
}

/// On the wall clock, with the laws inside the supervisor and the standbys waiting with
/// `spin-then-block`: no allocation either, whatever the machine's deadline misses.
#[test]
fn on_the_wall_clock_no_loop_process_allocates_per_tick_in_steady_state() {
    let extra = ["--standbys", "--inline-controllers", "--wait", "spin-then-block"];
    let lp = Loop::start_beside("heap-realtime", "4", &extra);
    let dir = lp.dir.clone();
    lp.finish();
    let processes = ["plant", "reference", "supervisor", "contact-b", "backlash-b"];
    // A tick the plant missed is one the others never saw: at least most of them.
    assert_allocation_free(&dir, &processes, 2000);
}
