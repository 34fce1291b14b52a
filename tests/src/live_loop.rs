//! The harness's realtime process set (the monitor, bridge and live-operation tests):
//! started by launch.sh in the test's own namespace, pinned to CPU 0 so what the test
//! runs beside it has the other core, one at a time (`crate::realtime`), and torn down
//! (nothing left behind) however the test ends.

#![allow(clippy::unwrap_used)] // test support: a failed step is a failed test

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use serde_json::Value;

use crate::{
    Proc, bin, bin_dir, code, eventually, iceoryx_files, kill_set, namespace, processes_mentioning,
    root, run, scratch,
};

/// How long one command of a test may take.
pub const LONG: Duration = Duration::from_secs(60);

/// A realtime process set started by launch.sh, killed (and its namespace cleaned) on drop.
#[derive(Debug)]
pub struct Loop {
    /// The loop's namespace (the test's own).
    pub ns: String,
    /// The test's scratch directory, launch.sh's `--out`.
    pub dir: PathBuf,
    launch: Option<Proc>,
    /// The machine's turn (`crate::realtime` or `crate::beside`).
    _turn: crate::Turn,
}

impl Loop {
    /// Starts the set; `duration` "0" runs until stopped. The loop is pinned to one core
    /// (as live.rs does) so the monitors under test have the other.
    pub fn start(test: &str, duration: &str, extra: &[&str]) -> Loop {
        Loop::start_serialised(crate::realtime(), namespace(test), scratch(test), duration, extra)
    }

    /// [`Loop::start`] for a test no deadline miss can fail: beside other such loops.
    pub fn start_beside(test: &str, duration: &str, extra: &[&str]) -> Loop {
        Loop::start_serialised(crate::beside(), namespace(test), scratch(test), duration, extra)
    }

    /// Starts the set in namespace `ns` with its turn `serial` already taken.
    pub fn start_serialised(
        serial: crate::Turn,
        ns: String,
        dir: PathBuf,
        duration: &str,
        extra: &[&str],
    ) -> Loop {
        let launch = spawn_launch(&ns, &dir, "realtime", duration, extra);
        Loop { launch: Some(launch), ns, dir, _turn: serial }
    }

    /// Starts the set in lockstep (the plant waits for every command), until stopped. It
    /// runs flat out on CPU 0, so it takes the machine's turn too.
    pub fn start_lockstep(test: &str, extra: &[&str]) -> Loop {
        let turn = crate::realtime();
        let (ns, dir) = (namespace(test), scratch(test));
        let launch = spawn_launch(&ns, &dir, "lockstep", "0", extra);
        Loop { launch: Some(launch), ns, dir, _turn: turn }
    }

    pub fn lashctl(&self, args: &[&str]) -> Command {
        let mut c = Command::new(bin("lashctl"));
        // The subcommand, the namespace, then the rest (which may end in a flag whose
        // value the caller appends).
        c.args(&args[..1]).args(["--namespace", &self.ns]).args(&args[1..]);
        c
    }

    pub fn status(&self) -> Value {
        let out = run("lashctl status", &mut self.lashctl(&["status", "--json"]), LONG);
        serde_json::from_slice(&out.stdout).unwrap_or_default()
    }

    /// Waits until the supervisor reports `n` warm instances and the loop has ticked a
    /// while.
    pub fn wait_up(&self, n: usize) {
        let up = eventually(Duration::from_secs(30), || {
            let s = self.status();
            s["tick"].as_u64().is_some_and(|t| t > 300)
                && s["instances"]
                    .as_array()
                    .is_some_and(|v| v.len() == n && v.iter().all(|i| i["warm"] == true))
        });
        assert!(up, "the loop did not come up: {}", self.status());
    }

    /// Stops an endless set with SIGTERM (launch.sh exits 143) and checks that nothing
    /// of the namespace is left: no process, no iceoryx2 file (the monitors' included).
    pub fn stop(mut self) {
        let p = self.launch.take().unwrap();
        p.signal(libc::SIGTERM);
        let out = p.wait(Duration::from_secs(30));
        assert_eq!(code(&out.status), 143, "{}", String::from_utf8_lossy(&out.stderr));
        self.assert_clean();
    }

    /// Sends the launcher SIGTERM and returns its output, whatever its exit code (for a
    /// test whose loop may already have failed).
    pub fn terminate(mut self) -> std::process::Output {
        let p = self.launch.take().unwrap();
        p.signal(libc::SIGTERM);
        p.wait(Duration::from_secs(30))
    }

    /// [`Loop::stop`], then the trace rows and the events, each row split at commas.
    pub fn stop_and_read(self) -> (Vec<Vec<String>>, Vec<Vec<String>>) {
        let dir = self.dir.clone();
        self.stop();
        let read = |f: &str| -> Vec<Vec<String>> {
            std::fs::read_to_string(dir.join(f))
                .unwrap()
                .lines()
                .skip(1)
                .map(|l| l.split(',').map(str::to_string).collect())
                .collect()
        };
        (read("trace.csv"), read("events.csv"))
    }

    /// Waits for a set with a duration to finish by itself (exit 0), then checks.
    pub fn finish(mut self) {
        let out = self.launch.take().unwrap().wait(LONG);
        assert_eq!(code(&out.status), 0, "launch.sh: {}", String::from_utf8_lossy(&out.stderr));
        self.assert_clean();
    }

    pub fn assert_clean(&self) {
        assert!(eventually(Duration::from_secs(5), || processes_mentioning(&self.ns).is_empty()));
        assert!(
            eventually(Duration::from_secs(5), || iceoryx_files(&self.ns).is_empty()),
            "left: {:?}",
            iceoryx_files(&self.ns)
        );
    }
}

impl Drop for Loop {
    /// A failing test still leaves nothing behind.
    fn drop(&mut self) {
        if let Some(p) = self.launch.take() {
            kill_set(p, &self.ns);
        }
    }
}

fn spawn_launch(ns: &str, dir: &Path, clock: &str, duration: &str, extra: &[&str]) -> Proc {
    let mut cmd = Command::new(root().join("scripts/launch.sh"));
    cmd.args(["--clock", clock, "--duration", duration, "--cpus", "0", "--namespace", ns])
        .arg("--out")
        .arg(dir)
        .args(extra)
        .env("LASHLESS_BIN_DIR", bin_dir())
        .process_group(0);
    Proc::spawn("launch.sh", &mut cmd)
}
