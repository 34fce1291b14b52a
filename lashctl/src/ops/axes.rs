//! `lashctl up --axes N`: N independent loops at once, one per axis, as a machine that
//! drives several axes runs them (docs/architecture.md §3, "Many axes").
//!
//! Axis i (1..=N) is a whole `lashctl up` of its own — this program re-run with the same
//! options, namespace `<NS>-<i>` and results in `DIR/axis-<i>/` — so each axis has its
//! own process set, recorder and teardown, and one axis that fails does not stop the
//! others. Each axis's output goes to `DIR/axis-<i>.log` and is printed once it ends.
//! SIGINT and SIGTERM stop every axis (exit 130 and 143).

use std::ffi::OsString;
use std::path::Path;
use std::time::Duration;

use lashless::io::topics::validate_namespace;
use lashless_process::runtime::RunError;
use lashless_process::set::{Placement, ProcessSet, Role};

use super::up::UpArgs;
use crate::common::output::out;

/// Most axes one launcher runs: each is five to eight processes.
pub const MAX_AXES: u32 = 64;

/// How long a stopped axis may take: its own launcher stops its set with a grace of
/// [`lashless_process::set::STOP_GRACE`] and then cleans its namespace.
const AXIS_STOP_GRACE: Duration = Duration::from_secs(20);

/// The options an axis's own `lashctl up` is given: the launcher's, without `--axes`,
/// `--namespace` and `--out`, then the axis's namespace and folder.
fn axis_args(argv: &[OsString], namespace: &str, out: &Path) -> Vec<OsString> {
    const OWN: [&str; 3] = ["--axes", "--namespace", "--out"];
    let mut args: Vec<OsString> = vec!["up".into()];
    let mut it = argv.iter();
    while let Some(a) = it.next() {
        let text = a.to_string_lossy();
        if OWN.contains(&text.as_ref()) {
            it.next();
        } else if !OWN.iter().any(|o| text.starts_with(&format!("{o}="))) {
            args.push(a.clone());
        }
    }
    args.extend(["--namespace".into(), namespace.into(), "--out".into(), out.into()]);
    args
}

/// The namespace of axis `i`.
pub fn axis_namespace(namespace: &str, i: u32) -> String {
    format!("{namespace}-{i}")
}

/// Runs `args.axes` loops; `argv` is the `up` command's own arguments (after `up`).
pub fn run(args: &UpArgs, argv: &[OsString], dir: &Path) -> Result<(), RunError> {
    super::up::catch_signals();
    let n = args.axes;
    for i in 1..=n {
        validate_namespace(&axis_namespace(&args.namespace, i)).map_err(RunError::BadInput)?;
    }
    // Everything else an axis would refuse, refused once before anything starts.
    super::up::check(args)?;
    let exe = std::env::current_exe()
        .map_err(|e| RunError::Runtime(format!("cannot tell where lashctl is installed: {e}")))?;
    std::fs::create_dir_all(dir)
        .map_err(|e| RunError::Runtime(format!("{}: {e}", dir.display())))?;
    let mut procs = ProcessSet::new(Placement::default());
    let log = |i: u32| dir.join(format!("axis-{i}.log"));
    let mut started = 0;
    for i in 1..=n {
        let ns = axis_namespace(&args.namespace, i);
        let role = Role::new(&format!("axis-{i}"), &exe, false).args(axis_args(
            argv,
            &ns,
            &dir.join(format!("axis-{i}")),
        ));
        let _ = std::fs::remove_file(log(i));
        if let Err(e) = procs.start(role, Some(&log(i))) {
            procs.stop(AXIS_STOP_GRACE);
            return Err(RunError::Runtime(format!("cannot start axis {i}: {e}")));
        }
        started += 1;
    }
    eprintln!(
        "lashctl up: {started} axes, namespaces {}-1..{}-{n}, results in {}/axis-<i>/",
        args.namespace,
        args.namespace,
        dir.display()
    );
    let signal = loop {
        if let Some(sig) = super::up::signal_received() {
            eprintln!("lashctl up: interrupted; stopping {n} axes");
            procs.stop(AXIS_STOP_GRACE);
            break Some(sig);
        }
        if procs.running() == 0 {
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    for i in 1..=n {
        let text = std::fs::read_to_string(log(i)).unwrap_or_default();
        out!("axis {i} (namespace {}):", axis_namespace(&args.namespace, i));
        for line in text.lines() {
            out!("  {line}");
        }
    }
    if let Some(sig) = signal {
        std::process::exit(128 + sig);
    }
    let failed: Vec<(u32, i32)> = (1..=n)
        .filter_map(|i| procs.ended(&format!("axis-{i}")).filter(|&c| c != 0).map(|c| (i, c)))
        .collect();
    if failed.is_empty() {
        return Ok(());
    }
    let named: Vec<String> =
        failed.iter().map(|(i, c)| format!("axis {i} (exit {c}, {})", log(*i).display())).collect();
    let message = format!("{} of {n} axes failed: {}", failed.len(), named.join(", "));
    Err(if failed.iter().all(|&(_, c)| c == 2) {
        RunError::BadInput(message)
    } else {
        RunError::Runtime(message)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn words(args: &[OsString]) -> Vec<String> {
        args.iter().map(|a| a.to_string_lossy().into_owned()).collect()
    }

    #[test]
    fn an_axis_gets_the_launchers_options_with_its_own_namespace_and_folder() {
        let argv: Vec<OsString> = [
            "--axes",
            "4",
            "--clock",
            "lockstep",
            "--namespace=x",
            "--out",
            "/r",
            "--plant",
            "drv --out y",
            "--axes=2",
            "--duration",
            "3",
        ]
        .map(OsString::from)
        .to_vec();
        assert_eq!(
            words(&axis_args(&argv, "x-2", Path::new("/r/axis-2"))),
            [
                "up",
                "--clock",
                "lockstep",
                "--plant",
                "drv --out y",
                "--duration",
                "3",
                "--namespace",
                "x-2",
                "--out",
                "/r/axis-2"
            ]
        );
    }
}
