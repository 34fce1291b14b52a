//! Bad input exits 2 with a message naming the value; lashctl's file formats.

#![allow(clippy::unwrap_used)]

use std::process::Command;
use std::time::Duration;

use lashless_tests::{bin, code, run, scratch};

const LONG: Duration = Duration::from_secs(120);

fn lashctl(args: &[&str]) -> (i32, String, String) {
    let out = run("lashctl", Command::new(bin("lashctl")).args(args), LONG);
    (
        code(&out.status),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn bad_values_exit_2_and_name_the_value() {
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/default.toml");
    let cases: [(&[&str], &[&str]); 6] = [
        (&["sim", "--backlash", "-0.1"], &["backlash_rad", "-0.1"]),
        (&["sim", "--scenario", "drive", "--config", config], &["--scenario", "drive", "--config"]),
        (&["sim", "--freq", "NaN"], &["frequency_hz", "NaN"]),
        (&["sim", "--scenario", "bogus"], &["\"bogus\"", "nominal"]),
        (&["sim", "--compensation", "magic"], &["'magic'"]),
        (&["sim", "--duration", "-3"], &["duration_s", "-3"]),
    ];
    for (args, needles) in cases {
        let (rc, _, err) = lashctl(args);
        assert_eq!(rc, 2, "{args:?}: {err}");
        for n in needles {
            assert!(err.contains(n), "{args:?} should mention {n}: {err}");
        }
    }
}

#[test]
fn a_bad_wait_strategy_or_spin_budget_exits_2_naming_it() {
    let cases: [(&str, &[&str], &[&str]); 3] = [
        ("plant-proc", &["--wait", "nap"], &["nap", "--wait"]),
        (
            "supervisor-proc",
            &["--wait", "spin-then-block", "--spin-us", "-5"],
            &["--spin-us", "-5"],
        ),
        ("controller-proc", &["--slot", "contact", "--spin-us", "NaN"], &["--spin-us", "NaN"]),
    ];
    for (exe, args, needles) in cases {
        let out =
            run(exe, Command::new(bin(exe)).args(["--namespace", "badwait"]).args(args), LONG);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(code(&out.status), 2, "{exe} {args:?}: {err}");
        for n in needles {
            assert!(err.contains(n), "{exe} {args:?} should mention {n}: {err}");
        }
    }
}

#[test]
fn a_bad_subscriber_count_in_the_environment_exits_2_naming_it() {
    for bad in ["3", "many", "1000"] {
        let out = run(
            "plant-proc",
            Command::new(bin("plant-proc"))
                .args(["--namespace", "badsubs", "--clock", "lockstep"])
                .env("LASHLESS_MAX_SUBSCRIBERS", bad),
            LONG,
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(code(&out.status), 2, "{bad}: {err}");
        assert!(err.contains("LASHLESS_MAX_SUBSCRIBERS") && err.contains(bad), "{bad}: {err}");
    }
    let _ = Command::new(bin("lashctl")).args(["cleanup", "--namespace", "badsubs"]).output();
}

#[test]
fn a_non_numeric_torque_cell_exits_2_naming_line_and_cell() {
    let dir = scratch("badtorque");
    let input = dir.join("in.csv");
    std::fs::write(&input, "t,torque\n0,1\n0.001,1.5\n0.002,abc\n").unwrap();
    let out = dir.join("out.csv");
    let (rc, _, err) = lashctl(&[
        "replay-plant",
        "--torque",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(rc, 2, "{err}");
    assert!(err.contains("line 4") && err.contains("\"abc\"") && err.contains("torque"), "{err}");
    assert!(!out.exists(), "no output on bad input");
}

#[test]
fn a_config_key_of_the_wrong_type_or_unknown_exits_2() {
    let dir = scratch("cfgtype");
    for (text, needle) in [
        ("[reference]\nfrequency_hz = \"fast\"\n", "frequency_hz"),
        ("[plant]\nbacklash = 0.1\n", "backlash"),
    ] {
        let cfg = dir.join("c.toml");
        std::fs::write(&cfg, text).unwrap();
        let (rc, _, err) = lashctl(&["sim", "--config", cfg.to_str().unwrap()]);
        assert_eq!(rc, 2, "{err}");
        assert!(err.contains(needle), "{err}");
    }
}

/// A 2 s torque profile that drives the drive back and forth through the gap about 50
/// times: 60 N·m at 12 Hz (see the plant's own convergence test for the physics).
fn profile() -> String {
    let mut s = String::from("t,torque\n");
    for k in 0..2000 {
        let t = k as f64 * 0.001;
        s.push_str(&format!("{t},{}\n", 60.0 * (2.0 * std::f64::consts::PI * 12.0 * t).sin()));
    }
    s
}

fn replay(dir: &std::path::Path, name: &str, extra: &[&str]) -> Vec<Vec<f64>> {
    let input = dir.join("profile.csv");
    let out = dir.join(name);
    let mut args =
        vec!["replay-plant", "--torque", input.to_str().unwrap(), "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    let (rc, _, err) = lashctl(&args);
    assert_eq!(rc, 0, "{err}");
    let text = std::fs::read_to_string(out).unwrap();
    assert!(text.starts_with("t,theta_m,theta_l,omega_m,omega_l,shaft_torque\n"));
    text.lines().skip(1).map(|l| l.split(',').map(|c| c.parse().unwrap()).collect()).collect()
}

#[test]
fn replay_plant_at_default_settings_matches_a_much_finer_solution_within_1e_4_rad() {
    let dir = scratch("replay");
    std::fs::write(dir.join("profile.csv"), profile()).unwrap();
    let coarse = replay(&dir, "default.csv", &[]);
    let fine = replay(&dir, "fine.csv", &["--substeps", "1024"]);
    assert_eq!(coarse.len(), 2000, "one row per input row");
    // Count traversals of the gap: changes of the contact side (θd beyond ±a).
    let mut side = 0;
    let mut traversals = 0;
    for r in &fine {
        let theta_d = r[1] - r[2];
        let now = if theta_d > 0.1 {
            1
        } else if theta_d < -0.1 {
            -1
        } else {
            side
        };
        if now != side && side != 0 {
            traversals += 1;
        }
        side = now;
    }
    assert!((40..=70).contains(&traversals), "profile crosses the gap {traversals} times");
    let worst = |col: usize| {
        coarse.iter().zip(&fine).map(|(a, b)| (a[col] - b[col]).abs()).fold(0.0, f64::max)
    };
    let (dm, dl) = (worst(1), worst(2));
    assert!(dm < 1e-4 && dl < 1e-4, "default vs fine: θm {dm:e}, θl {dl:e} rad");
    // Rows are the state at the end of each input period.
    assert!((coarse[0][0] - 0.001).abs() < 1e-15);
}

#[test]
fn a_sweep_runs_its_grid_in_order_and_every_cell_matches_lashctl_sim_bit_for_bit() {
    let dir = scratch("sweep");
    let out = dir.join("out");
    let (rc, stdout, err) = lashctl(&[
        "sweep",
        "--param",
        "backlash=0.08,0.12",
        "--compensation",
        "paper,adaptive",
        "--duration",
        "3",
        "--jobs",
        "2",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(rc, 0, "{err}");
    let text = std::fs::read_to_string(out.join("sweep.json")).unwrap();
    let sweep: serde_json::Value = serde_json::from_str(&text).unwrap();
    let printed: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(printed, sweep, "--json prints sweep.json");
    assert_eq!(sweep["params"], serde_json::json!(["backlash"]));
    assert_eq!(sweep["compensations"], serde_json::json!(["paper", "adaptive"]));
    let cells = sweep["cells"].as_array().unwrap();
    let grid = [("0.08", "paper"), ("0.08", "adaptive"), ("0.12", "paper"), ("0.12", "adaptive")];
    assert_eq!(cells.len(), grid.len());
    for (cell, (backlash, compensation)) in cells.iter().zip(grid) {
        assert_eq!(cell["params"]["backlash"].as_f64(), backlash.parse().ok(), "{cell}");
        assert_eq!(cell["compensation"], compensation, "{cell}");
        let (rc, sim, err) = lashctl(&[
            "sim",
            "--json",
            "--backlash",
            backlash,
            "--compensation",
            compensation,
            "--duration",
            "3",
        ]);
        assert_eq!(rc, 0, "{err}");
        let sim: serde_json::Value = serde_json::from_str(&sim).unwrap();
        let (swept, alone) = (cell["metrics"].as_object().unwrap(), sim.as_object().unwrap());
        assert_eq!(swept.keys().collect::<Vec<_>>(), alone.keys().collect::<Vec<_>>());
        for (key, v) in alone {
            // Both print the shortest text that reads back as the same f64, so equal
            // numbers are equal bits.
            let bits = |v: &serde_json::Value| v.as_f64().map(f64::to_bits);
            assert_eq!(bits(&swept[key]), bits(v), "{backlash} {compensation} {key}");
        }
    }
    let md = std::fs::read_to_string(out.join("sweep.md")).unwrap();
    assert!(md.contains("| backlash (rad) | `paper` | `adaptive` |"), "{md}");
    for metric in ["rms_error", "mean_impact_velocity", "max_impact_velocity", "torque_variation"] {
        let png = std::fs::read(out.join(format!("{metric}.png"))).unwrap();
        assert!(png.len() > 1000 && png.starts_with(b"\x89PNG\r\n\x1a\n"), "{metric}.png");
    }
}

#[test]
fn a_sweep_with_a_bad_param_value_or_compensation_exits_2_naming_it_before_running() {
    let dir = scratch("badsweep");
    let out = dir.join("out");
    let cases: [(&[&str], &[&str]); 5] = [
        (&["--param", "nonsense=1"], &["\"nonsense\"", "backlash, backlash-drift-to"]),
        (&["--param", "backlash=abc"], &["backlash", "\"abc\""]),
        (&["--param", "backlash=0.1,-1"], &["backlash=-1", "backlash_rad"]),
        (&["--param", "backlash=0.1", "--compensation", "foo"], &["\"foo\"", "pi-p"]),
        (&["--param", "freq=1", "--jobs", "0"], &["--jobs"]),
    ];
    for (args, needles) in cases {
        let mut all = vec!["sweep", "--out", out.to_str().unwrap()];
        all.extend_from_slice(args);
        let (rc, _, err) = lashctl(&all);
        assert_eq!(rc, 2, "{args:?}: {err}");
        for n in needles {
            assert!(err.contains(n), "{args:?} should mention {n}: {err}");
        }
        assert!(!out.exists(), "{args:?}: nothing is written on bad input");
    }
}

#[test]
fn an_mcap_path_that_cannot_be_created_exits_1_and_a_file_that_is_not_mcap_exits_2_naming_it() {
    let (rc, _, err) = lashctl(&["sim", "--duration", "0.1", "--out", "/nonexistent-dir/run.mcap"]);
    assert_eq!(rc, 1, "{err}");
    assert!(err.contains("/nonexistent-dir/run.mcap"), "{err}");
    let dir = scratch("badmcap");
    let bad = dir.join("bad.mcap");
    std::fs::write(&bad, "not an mcap file\n").unwrap();
    for cmd in ["metrics", "plot"] {
        let mut args = vec![cmd, bad.to_str().unwrap()];
        let png = dir.join("bad.png");
        if cmd == "plot" {
            args.extend(["--out", png.to_str().unwrap()]);
        }
        let (rc, _, err) = lashctl(&args);
        assert_eq!(rc, 2, "{cmd}: {err}");
        assert!(err.contains("bad.mcap"), "{cmd}: {err}");
    }
}

#[test]
fn a_simulated_mcap_recording_has_the_runs_metrics_and_a_closed_stdout_is_no_panic() {
    let dir = scratch("simmcap");
    let mcap = dir.join("run.mcap");
    let (rc, sim_json, err) = lashctl(&["sim", "--json", "--out", mcap.to_str().unwrap()]);
    assert_eq!(rc, 0, "{err}");
    let (rc, from_file, err) = lashctl(&["metrics", mcap.to_str().unwrap()]);
    assert_eq!(rc, 0, "{err}");
    assert_eq!(from_file, sim_json, "the recording's /trace is the run's trace");
    // A reader that stops reading (`| head -1`): the output ends, nothing panics.
    let mut child = Command::new(bin("lashctl"))
        .arg("metrics")
        .arg(&mcap)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(code(&out.status), 0, "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// Inputs without bounds: an endless torque file, a substep count
/// four billion, gaps, amplitudes and torque limits of 1e300, a config of one 2 MB line:
/// each exits 2 naming the value or the limit, quickly and without echoing the input.
#[test]
fn unbounded_inputs_exit_2_naming_the_limit_without_echoing_them() {
    let dir = scratch("bounded");
    let out = run(
        "lashctl replay-plant",
        Command::new(bin("lashctl"))
            .args(["replay-plant", "--torque", "/dev/zero", "--out"])
            .arg(dir.join("out.csv")),
        LONG,
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(code(&out.status), 2, "{err}");
    assert!(err.contains("/dev/zero") && err.contains("64 MiB"), "{err}");
    let torque = dir.join("torque.csv");
    std::fs::write(&torque, "t,torque\n0,1\n0.001,1\n").unwrap();
    let out = run(
        "lashctl replay-plant",
        Command::new(bin("lashctl"))
            .args(["replay-plant", "--substeps", "4000000000", "--torque"])
            .arg(&torque)
            .arg("--out")
            .arg(dir.join("out.csv")),
        LONG,
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(code(&out.status), 2, "{err}");
    assert!(err.contains("4000000000") && err.contains("4096"), "{err}");
    for (args, named) in [
        (&["--amplitude", "1e300"][..], "amplitude_rad"),
        (&["--backlash", "1e300"][..], "backlash_rad"),
        (&["--backlash", "2"][..], "±1 rad"),
    ] {
        let (c, _, err) = lashctl(&[&["sim"][..], args].concat());
        assert_eq!(c, 2, "{args:?}: {err}");
        assert!(err.contains(named), "{args:?}: {err}");
    }
    let cfg = dir.join("limit.toml");
    std::fs::write(&cfg, "[supervisor]\ntorque_limit_nm = 1e300\n").unwrap();
    let (c, _, err) = lashctl(&["sim", "--config", cfg.to_str().unwrap()]);
    assert_eq!(c, 2, "{err}");
    assert!(err.contains("torque_limit_nm"), "{err}");
    // One long line: the message quotes at most ~200 bytes of it.
    std::fs::write(&cfg, format!("[plant]\nbacklash_rad = \"{}\"\n", "x".repeat(900_000))).unwrap();
    let (c, _, err) = lashctl(&["sim", "--config", cfg.to_str().unwrap()]);
    assert_eq!(c, 2, "{err}");
    assert!(err.len() < 2000, "{} bytes of message", err.len());
    std::fs::write(&cfg, "#".repeat(2 << 20)).unwrap();
    let (c, _, err) = lashctl(&["sim", "--config", cfg.to_str().unwrap()]);
    assert_eq!(c, 2, "{err}");
    assert!(err.contains("1 MiB") && err.len() < 2000, "{err}");
}

/// `swap` and `status` with no loop running exit 1 saying no loop answers, and leave
/// nothing (iceoryx2 creates a node counter for any node, theirs included).
#[test]
fn swap_and_status_against_no_loop_exit_1_and_leave_no_file() {
    let ns = lashless_tests::namespace("noloop");
    for args in [&["status"][..], &["swap", "--slot", "contact", "--to", "contact-b"][..]] {
        let (c, _, err) = lashctl(&[args, &["--namespace", &ns][..]].concat());
        assert_eq!(c, 1, "{args:?}: {err}");
        assert!(
            lashless_tests::iceoryx_files(&ns).is_empty(),
            "{args:?} left {:?}",
            lashless_tests::iceoryx_files(&ns)
        );
    }
}

/// The namespace limit is the one iceoryx2's socket paths leave, 38 characters: one
/// more exits 2 everywhere, at the argument (past it iceoryx2 fails deep inside, with
/// `listener on "sensor": ResourceCreationFailed`); 38 runs.
#[test]
fn a_namespace_longer_than_the_socket_paths_allow_exits_2_and_the_longest_runs() {
    let long = "n".repeat(39);
    for (exe, args) in [
        ("lashctl", vec!["status", "--namespace", &long]),
        ("lashctl", vec!["echo", "sensor", "--namespace", &long]),
        ("plant-proc", vec!["--namespace", &long]),
        ("supervisor-proc", vec!["--namespace", &long]),
    ] {
        let out = run(exe, Command::new(bin(exe)).args(&args), LONG);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(code(&out.status), 2, "{exe} {args:?}: {err}");
        assert!(err.contains("1-38 characters"), "{exe}: {err}");
    }
    let out = run(
        "launch.sh",
        Command::new(lashless_tests::root().join("scripts/launch.sh")).args(["--namespace", &long]),
        LONG,
    );
    assert_eq!(code(&out.status), 2, "{}", String::from_utf8_lossy(&out.stderr));
    // 38 bytes: the supervisor's longest-named listener (control/backlash) is created.
    let ns = format!("{}{}", lashless_tests::namespace("ns"), "x".repeat(38))
        .chars()
        .take(38)
        .collect::<String>();
    let mut c = Command::new(bin("supervisor-proc"));
    c.args(["--namespace", &ns, "--clock", "lockstep"]);
    let p = lashless_tests::Proc::spawn("supervisor-proc", &mut c);
    // Its listeners come before its publishers: a cycle publisher means all were made.
    let cycle = lashless::io::topics::TopicId::Cycle;
    assert!(lashless_tests::eventually(LONG, || lashless_tests::publishes(&ns, cycle)));
    p.signal(libc::SIGINT);
    let out = p.wait(LONG);
    assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stderr));
    // A bare process keeps iceoryx2's node counter (launch.sh's teardown removes it).
    let (c, _, err) = lashctl(&["cleanup", "--namespace", &ns]);
    assert_eq!(c, 0, "{err}");
    assert!(
        lashless_tests::eventually(Duration::from_secs(5), || lashless_tests::iceoryx_files(&ns)
            .is_empty()),
        "left: {:?}",
        lashless_tests::iceoryx_files(&ns)
    );
}

/// What would take the machine's memory or threads is refused before anything runs, and
/// the message names the value and the bound: a sweep's `--jobs`, a grid of 10⁶ points
/// (×5 compensations), an in-process run of 10⁸ ticks, and a miss rate its bursts cannot
/// reach (bursts of mean length 1 miss at most every other tick).
#[test]
fn a_sweep_or_sim_beyond_the_machine_and_an_unreachable_miss_rate_exit_2_naming_the_bound() {
    let dir = scratch("beyond");
    let out = dir.join("out");
    let out = out.to_str().unwrap();
    let (c, _, err) =
        lashctl(&["sweep", "--param", "backlash=0.05,0.1", "--jobs", "100000", "--out", out]);
    assert_eq!(c, 2, "{err}");
    assert!(err.contains("--jobs 100000") && err.contains("256"), "{err}");
    let values = |from: f64, step: f64| {
        (0..1000).map(|i| format!("{}", from + i as f64 * step)).collect::<Vec<_>>().join(",")
    };
    let (backlash, freq) =
        (format!("backlash={}", values(0.01, 1e-4)), format!("freq={}", values(0.1, 1e-3)));
    let (c, _, err) = lashctl(&["sweep", "--param", &backlash, "--param", &freq, "--out", out]);
    assert_eq!(c, 2, "{err}");
    assert!(err.contains("5000000 cells") && err.contains("10000"), "{err}");
    assert!(!dir.join("out").exists(), "a refused sweep made its folder");
    let (c, _, err) = lashctl(&["sim", "--duration", "100000"]);
    assert_eq!(c, 2, "{err}");
    assert!(err.contains("100000000 ticks") && err.contains("2 GiB"), "{err}");
    let (c, _, err) = lashctl(&["sim", "--duration", "1", "--miss-rate", "0.7"]);
    assert_eq!(c, 2, "{err}");
    assert!(err.contains("--miss-rate 0.7") && err.contains("at most 0.5"), "{err}");
    let (c, _, err) =
        lashctl(&["sim", "--duration", "1", "--miss-rate", "0.7", "--miss-burst", "3"]);
    assert_eq!(c, 0, "bursts of 3 reach 0.75: {err}");
}

/// The state letter of a running process (`/proc/PID/stat`'s third field).
fn state(pid: u32) -> Option<char> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    stat.rsplit_once(") ")?.1.chars().next()
}

/// CPU time a process has used, s.
fn cpu_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let fields: Vec<&str> = stat.rsplit_once(") ").map_or("", |s| s.1).split(' ').collect();
    let ticks = |i: usize| fields.get(i).and_then(|f| f.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

/// Ctrl-C and SIGTERM end the offline commands at once: `sim` blocked on a `--misses`
/// FIFO nobody writes, and a sweep in the middle of its runs. Before, a stop flag they
/// never read swallowed both signals and only SIGKILL ended them.
#[test]
fn ctrl_c_and_sigterm_stop_the_offline_commands() {
    use std::os::unix::process::ExitStatusExt as _;
    lashless_tests::default_signal_dispositions();
    let dir = scratch("offline-signals");
    let fifo = dir.join("misses.csv");
    let path = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo on a NUL-terminated path of our own scratch folder.
    assert_eq!(unsafe { libc::mkfifo(path.as_ptr(), 0o600) }, 0);
    let sim = lashless_tests::Proc::spawn(
        "sim",
        Command::new(bin("lashctl")).args(["sim", "--duration", "1", "--misses"]).arg(&fifo),
    );
    // Asleep in open(2): its start-up, a handler's installation among it, is behind it.
    assert!(lashless_tests::eventually(Duration::from_secs(20), || state(sim.pid()) == Some('S')));
    sim.signal(libc::SIGINT);
    let out = sim.wait(Duration::from_secs(10));
    assert_eq!(out.status.signal(), Some(libc::SIGINT), "sim: {:?}", out.status);

    let values = (1..=200).map(|i| format!("{}", 0.01 + i as f64 * 1e-4)).collect::<Vec<_>>();
    let sweep = lashless_tests::Proc::spawn(
        "sweep",
        Command::new(bin("lashctl"))
            .args(["sweep", "--compensation", "paper", "--duration", "200", "--param"])
            .arg(format!("backlash={}", values.join(",")))
            .arg("--out")
            .arg(dir.join("sweep")),
    );
    // Well into its runs: a few tenths of a second of CPU.
    assert!(lashless_tests::eventually(Duration::from_secs(60), || cpu_s(sweep.pid()) >= 0.3));
    sweep.signal(libc::SIGTERM);
    let out = sweep.wait(Duration::from_secs(10));
    assert_eq!(out.status.signal(), Some(libc::SIGTERM), "sweep: {:?}", out.status);
}

/// Three messages that named the wrong thing or came too late: `metrics` of a trace that
/// ends before its window gave a perfect 0.0 for every metric with exit 0; `check-driver
/// --rate 1e12` blamed `--duration`; `record --metrics` on a path that cannot be written
/// said so only when the recording ended.
#[test]
fn metrics_without_a_window_a_rate_beyond_1_mhz_and_an_unwritable_metrics_path_are_named_at_once() {
    let dir = scratch("named-at-once");
    let trace = dir.join("short.csv");
    let (c, _, err) = lashctl(&["sim", "--duration", "2", "--out", trace.to_str().unwrap()]);
    assert_eq!(c, 0, "{err}");
    let (c, out, err) = lashctl(&["metrics", trace.to_str().unwrap()]);
    assert_eq!(c, 2, "{out}{err}");
    assert!(err.contains("no tick in the metrics window") && err.contains("6.25"), "{err}");
    let (c, out, err) = lashctl(&["metrics", trace.to_str().unwrap(), "--duration", "2"]);
    assert_eq!(c, 0, "{err}");
    let m: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(m["ticks_in_window"].as_u64().unwrap() >= 999, "{m}");

    let ns = lashless_tests::namespace("rate-1e12");
    let (c, _, err) = lashctl(&["check-driver", "--rate", "1e12", "--namespace", &ns]);
    assert_eq!(c, 2, "{err}");
    assert!(err.contains("--rate 1000000000000") && !err.contains("--duration"), "{err}");

    let ns = lashless_tests::namespace("record-metrics");
    let out_dir = dir.join("rec");
    let out = run(
        "lashctl record",
        Command::new(bin("lashctl"))
            .args(["record", "--namespace", &ns, "--metrics", "/nonexistent/m.json", "--out"])
            .arg(&out_dir),
        Duration::from_secs(10),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(code(&out.status), 1, "{err}");
    assert!(err.contains("/nonexistent/m.json"), "{err}");
    assert!(!out_dir.join("trace.csv").exists(), "a refused recording began its trace");
    assert!(
        lashless_tests::iceoryx_files(&ns).is_empty(),
        "{:?}",
        lashless_tests::iceoryx_files(&ns)
    );
}

/// A `--misses` file with a quoted cell left open, and traces with a NaN or an infinity
/// where a measurement must be, exit 2 naming the line and the cell: before, the first
/// was read as if closed and the others gave `null` metrics (exit 0) and drawn plots.
#[test]
fn an_unclosed_quote_in_a_misses_file_and_non_finite_trace_cells_exit_2_naming_them() {
    let dir = scratch("non-finite");
    let misses = dir.join("events.csv");
    std::fs::write(&misses, "tick,kind,detail\n5,deadline_miss,\"late, by far\n").unwrap();
    let (c, _, err) = lashctl(&["sim", "--duration", "1", "--misses", misses.to_str().unwrap()]);
    assert_eq!(c, 2, "{err}");
    assert!(err.contains("line 2") && err.contains("not closed"), "{err}");
    std::fs::write(&misses, "tick,kind,detail\n5,deadline_miss,\"late, \"\"by far\"\"\"\n")
        .unwrap();
    let (c, _, err) = lashctl(&["sim", "--duration", "1", "--misses", misses.to_str().unwrap()]);
    assert_eq!(c, 0, "a closed quote with a quote inside: {err}");

    let trace = dir.join("trace.csv");
    let (c, _, err) = lashctl(&["sim", "--duration", "2", "--out", trace.to_str().unwrap()]);
    assert_eq!(c, 0, "{err}");
    let text = std::fs::read_to_string(&trace).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    // Line 11 (tick 9) with `value` in `column`.
    let with = |column: &str, value: &str| {
        let at = header.iter().position(|h| *h == column).unwrap();
        let lines: Vec<String> = text
            .lines()
            .enumerate()
            .map(|(i, l)| {
                if i != 10 {
                    return l.to_string();
                }
                let mut cells: Vec<&str> = l.split(',').collect();
                cells[at] = value;
                cells.join(",")
            })
            .collect();
        let path = dir.join(format!("{column}-{value}.csv"));
        std::fs::write(&path, lines.join("\n") + "\n").unwrap();
        path
    };
    for (column, value) in [("theta_l", "NaN"), ("torque", "inf"), ("omega_m", "-inf")] {
        let path = with(column, value);
        for command in ["metrics", "plot"] {
            let mut args = vec![command, path.to_str().unwrap(), "--duration", "2"];
            let png = dir.join("plot.png");
            if command == "plot" {
                args = vec![command, path.to_str().unwrap(), "--out", png.to_str().unwrap()];
            }
            let (c, _, err) = lashctl(&args);
            assert_eq!(c, 2, "{command} {column}={value}: {err}");
            assert!(
                err.contains("line 11") && err.contains(column) && err.contains("finite"),
                "{command} {column}={value}: {err}"
            );
        }
    }
    // NaN where a column is optional is "not available" (a hardware trace's speeds).
    let (c, _, err) =
        lashctl(&["metrics", with("omega_m", "NaN").to_str().unwrap(), "--duration", "2"]);
    assert_eq!(c, 0, "{err}");
}

/// A node counter another user made for the namespace (here one rewritten to 16 zero
/// bytes and given to `nobody`, as that user could): every loop tool refuses the
/// namespace, naming the file and its owner — before, they failed with iceoryx2's
/// `UnableToGenerateUniqueNodeId`, or used the file another user could rewrite — and
/// `lashctl cleanup` removes it. Needs root, to give a file away.
#[test]
fn a_node_counter_of_another_user_is_refused_by_name_and_cleanup_removes_it() {
    use std::os::unix::fs::MetadataExt as _;
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: only root can give a file to another user");
        return;
    }
    let ns = lashless_tests::namespace("foreign-counter");
    // The counter's path, as iceoryx2 names it for this namespace.
    drop(lashless::io::ipc::Endpoint::open(&ns, "probe").unwrap());
    let counter = lashless_tests::iceoryx_files(&ns)
        .into_iter()
        .find(|f| f.to_string_lossy().ends_with("global_mgmt"))
        .expect("the namespace's node counter");
    std::fs::write(&counter, [0u8; 16]).unwrap();
    std::os::unix::fs::chown(&counter, Some(65534), Some(65534)).unwrap();
    for args in [&["status"][..], &["echo", "sensor", "--count", "1"][..]] {
        let (c, _, err) = lashctl(&[args, &["--namespace", &ns][..]].concat());
        assert_eq!(c, 1, "{args:?}: {err}");
        assert!(
            err.contains(&counter.display().to_string()) && err.contains("uid 65534"),
            "{args:?}: {err}"
        );
        assert_eq!(std::fs::metadata(&counter).unwrap().uid(), 65534, "{args:?} replaced it");
    }
    let (c, _, err) = lashctl(&["cleanup", "--namespace", &ns]);
    assert_eq!(c, 0, "{err}");
    assert!(!counter.exists(), "cleanup left {}", counter.display());
    let (c, _, err) = lashctl(&["status", "--namespace", &ns]);
    assert_eq!(c, 1, "{err}");
    assert!(err.contains("no supervisor is running"), "{err}");
    assert!(
        lashless_tests::iceoryx_files(&ns).is_empty(),
        "{:?}",
        lashless_tests::iceoryx_files(&ns)
    );
}

/// A command run by another user than the one whose loops made iceoryx2's directories
/// (here `nobody`, beside root's) says "permission denied" and names the directory,
/// and makes no file: before, iceoryx2's `InternalError` said nothing of why, after the
/// command had made the namespace's node counter as that user. Needs root, to run as
/// `nobody`.
#[test]
fn another_user_is_told_permission_denied_naming_the_directory() {
    use std::os::unix::process::CommandExt as _;
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: only root can run a command as another user");
        return;
    }
    // iceoryx2's directories as root's loops leave them (owner-only).
    let probe = lashless_tests::namespace("dirs-probe");
    drop(lashless::io::ipc::Endpoint::open(&probe, "probe").unwrap());
    let _ = lashless::io::ipc::cleanup_namespace(&probe);
    let ns = lashless_tests::namespace("as-nobody");
    let out = run(
        "lashctl status as nobody",
        Command::new(bin("lashctl")).args(["status", "--namespace", &ns]).uid(65534).gid(65534),
        LONG,
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(code(&out.status), 1, "{err}");
    assert!(err.contains("permission denied: /tmp/iceoryx2") && err.contains("uid 65534"), "{err}");
    assert!(
        lashless_tests::iceoryx_files(&ns).is_empty(),
        "{:?}",
        lashless_tests::iceoryx_files(&ns)
    );
}
