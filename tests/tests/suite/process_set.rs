//! The real binaries as a process set over iceoryx2, each test in its own namespace.

#![allow(clippy::unwrap_used)]

use std::os::unix::process::CommandExt;
use std::process::Command;
use std::time::Duration;

use lashless_tests::{
    Proc, bin, bin_dir, code, eventually, iceoryx_files, namespace, processes_mentioning,
    remove_iceoryx_files, root, run, scratch,
};

const LONG: Duration = Duration::from_secs(120);

fn launch(ns: &str, out: &std::path::Path, extra: &[&str]) -> Command {
    let mut cmd = Command::new(root().join("scripts/launch.sh"));
    cmd.args(["--namespace", ns, "--out"]).arg(out).args(extra).env("LASHLESS_BIN_DIR", bin_dir());
    cmd
}

fn only_node_counter_left(ns: &str) -> Vec<std::path::PathBuf> {
    iceoryx_files(ns)
        .into_iter()
        .filter(|p| !p.to_string_lossy().ends_with("global_mgmt"))
        .collect()
}

#[test]
fn lockstep_run_matches_in_process_simulation_bit_for_bit() {
    let ns = namespace("lockstep");
    let dir = scratch("lockstep");
    let out = run(
        "launch.sh",
        &mut launch(
            &ns,
            &dir,
            &["--clock", "lockstep", "--scenario", "nominal", "--duration", "2"],
        ),
        LONG,
    );
    assert_eq!(code(&out.status), 0, "launch.sh failed:\n{}", String::from_utf8_lossy(&out.stderr));
    let trace = std::fs::read_to_string(dir.join("trace.csv")).expect("trace.csv");
    assert_eq!(trace.lines().count(), 2001, "2000 ticks plus the header");
    assert!(
        trace
            .starts_with("tick,t,theta_r,theta_m,theta_l,omega_m,omega_l,shaft_torque,torque,mode")
    );
    let ticks: Vec<u64> =
        trace.lines().skip(1).map(|l| l.split(',').next().unwrap().parse().unwrap()).collect();
    assert_eq!(ticks, (0..2000).collect::<Vec<_>>(), "no tick may be missing");

    let metrics: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("metrics.json")).expect("metrics.json"),
    )
    .unwrap();
    for key in [
        "rms_error",
        "max_error",
        "impacts",
        "mean_impact_velocity",
        "max_impact_velocity",
        "torque_variation",
    ] {
        assert!(metrics.get(key).is_some_and(|v| v.is_number()), "metrics.json lacks {key}");
    }

    let sim_path = dir.join("sim.csv");
    let sim = run(
        "lashctl sim",
        Command::new(bin("lashctl"))
            .args(["sim", "--scenario", "nominal", "--duration", "2", "--out"])
            .arg(&sim_path),
        LONG,
    );
    assert_eq!(code(&sim.status), 0);
    let sim_trace = std::fs::read_to_string(&sim_path).unwrap();
    if let Some((i, (a, b))) =
        trace.lines().zip(sim_trace.lines()).enumerate().find(|(_, (a, b))| a != b)
    {
        panic!("traces differ at line {}:\n process set: {a}\n in process:  {b}", i + 1);
    }
    assert_eq!(trace, sim_trace);

    assert!(
        processes_mentioning(&ns).is_empty(),
        "processes left: {:?}",
        processes_mentioning(&ns)
    );
    assert!(iceoryx_files(&ns).is_empty(), "iceoryx2 files left: {:?}", iceoryx_files(&ns));
}

#[test]
fn ctrl_c_on_launch_stops_everything_and_leaves_no_process_and_no_file() {
    let ns = namespace("ctrlc");
    let dir = scratch("ctrlc");
    // Endless lockstep run in its own process group, as a shell would start it.
    let mut cmd = launch(&ns, &dir, &["--clock", "lockstep", "--duration", "0"]);
    cmd.process_group(0);
    let p = Proc::spawn("launch.sh", &mut cmd);
    let trace = dir.join("trace.csv");
    let running = eventually(Duration::from_secs(90), || {
        std::fs::read_to_string(&trace).is_ok_and(|t| t.lines().count() > 500)
    });
    // launch.sh forks short-lived subshells (its watch loop), which share its command
    // line for a moment; the steady count is what is asserted.
    let seven =
        running && eventually(Duration::from_secs(5), || processes_mentioning(&ns).len() == 7);
    if !seven {
        // Dropping the Proc kills launch.sh alone; its endless loop must not outlive us.
        let left = processes_mentioning(&ns);
        p.signal_group(libc::SIGKILL);
        remove_iceoryx_files(&ns);
        assert!(running, "the loop did not start");
        panic!("launch.sh, recorder and five loop processes expected: {left:?}");
    }
    p.signal_group(libc::SIGINT);
    let out = p.wait(Duration::from_secs(20));
    assert_eq!(code(&out.status), 130, "stderr:\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        eventually(Duration::from_secs(5), || processes_mentioning(&ns).is_empty()),
        "processes left: {:?}",
        processes_mentioning(&ns)
    );
    assert!(iceoryx_files(&ns).is_empty(), "iceoryx2 files left: {:?}", iceoryx_files(&ns));
    // Nothing recorded is lost: the partial trace is complete up to its last row.
    let text = std::fs::read_to_string(&trace).unwrap();
    let ticks: Vec<u64> =
        text.lines().skip(1).map(|l| l.split(',').next().unwrap().parse().unwrap()).collect();
    assert!(ticks.len() > 500);
    assert_eq!(ticks, (0..ticks.len() as u64).collect::<Vec<_>>());
    assert!(text.ends_with('\n'), "the last row is complete");
}

/// `--axes 2`: two loops at once, each a process set of its own in `<NS>-<i>` with its
/// results in `DIR/axis-<i>/`; in lockstep each is the simulation bit for bit. SIGTERM to
/// the launcher stops every axis (143) and leaves nothing behind; `--axes 0` is bad input.
#[test]
fn axes_run_independent_loops_each_in_its_own_namespace_and_folder() {
    let ns = namespace("axes");
    let dir = scratch("axes");
    let out = run("launch.sh", &mut launch(&ns, &dir, &["--axes", "0"]), LONG);
    assert_eq!(code(&out.status), 2);
    assert!(String::from_utf8_lossy(&out.stderr).contains("--axes 0"));
    let args = ["--axes", "2", "--clock", "lockstep", "--duration", "1"];
    let out = run("launch.sh", &mut launch(&ns, &dir, &args), LONG);
    let (stdout, stderr) =
        (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert_eq!(code(&out.status), 0, "{stdout}\n{stderr}");
    let sim_path = dir.join("sim.csv");
    let sim = Command::new(bin("lashctl"))
        .args(["sim", "--duration", "1", "--out"])
        .arg(&sim_path)
        .status()
        .unwrap();
    assert!(sim.success());
    let sim = std::fs::read_to_string(&sim_path).unwrap();
    for i in 1..=2 {
        let axis_ns = format!("{ns}-{i}");
        assert!(stdout.contains(&format!("axis {i} (namespace {axis_ns}):")), "{stdout}");
        let trace = std::fs::read_to_string(dir.join(format!("axis-{i}/trace.csv"))).unwrap();
        assert!(trace == sim, "axis {i}: the trace is not the simulation's");
        assert!(dir.join(format!("axis-{i}/metrics.json")).is_file());
        assert!(iceoryx_files(&axis_ns).is_empty(), "left: {:?}", iceoryx_files(&axis_ns));
    }
    assert!(processes_mentioning(&ns).is_empty(), "left: {:?}", processes_mentioning(&ns));

    let dir = scratch("axes-endless");
    let mut cmd = launch(&ns, &dir, &["--axes", "2", "--clock", "lockstep", "--duration", "0"]);
    cmd.process_group(0);
    let p = Proc::spawn("launch.sh", &mut cmd);
    let trace = |i: u32| dir.join(format!("axis-{i}/trace.csv"));
    let rows = |i: u32| std::fs::read_to_string(trace(i)).map_or(0, |t| t.lines().count());
    let running = eventually(Duration::from_secs(90), || rows(1) > 200 && rows(2) > 200);
    if !running {
        p.signal_group(libc::SIGKILL);
        for i in 1..=2 {
            remove_iceoryx_files(&format!("{ns}-{i}"));
        }
        panic!("the two axes did not both start");
    }
    p.signal(libc::SIGTERM);
    let out = p.wait(Duration::from_secs(60));
    assert_eq!(code(&out.status), 143, "{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        eventually(Duration::from_secs(5), || processes_mentioning(&ns).is_empty()),
        "processes left: {:?}",
        processes_mentioning(&ns)
    );
    for i in 1..=2 {
        let axis_ns = format!("{ns}-{i}");
        assert!(iceoryx_files(&axis_ns).is_empty(), "left: {:?}", iceoryx_files(&axis_ns));
        let text = std::fs::read_to_string(trace(i)).unwrap();
        assert!(text.ends_with('\n'), "axis {i}: the partial trace ends on a whole row");
    }
}

/// `--profile`: every tick's steps stamped by the plant, the supervisor and the
/// controllers, the timeline printed at the end and again by `lashctl profile`, each
/// step measured on every tick after the handshake; a folder without stamps is bad input.
#[test]
fn a_profiled_launch_gives_the_timeline_of_every_tick() {
    let ns = namespace("profile");
    let dir = scratch("profile");
    let args = ["--clock", "lockstep", "--duration", "1", "--profile"];
    let out = run("launch.sh", &mut launch(&ns, &dir, &args), LONG);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(code(&out.status), 0, "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("timeline of a tick"), "{stdout}");
    let json = run(
        "lashctl profile",
        Command::new(bin("lashctl")).arg("profile").arg(dir.join("profile")).arg("--json"),
        LONG,
    );
    assert_eq!(code(&json.status), 0, "{}", String::from_utf8_lossy(&json.stderr));
    let segments: Vec<serde_json::Value> = serde_json::from_slice(&json.stdout).unwrap();
    assert_eq!(segments.len(), 12, "{segments:?}");
    let p50 = |s: &serde_json::Value| s["p50_us"].as_f64().unwrap();
    for s in &segments {
        assert_eq!(s["ticks"], 999, "every tick after the handshake: {s}");
        assert!(p50(s) >= 0.0, "{s}");
    }
    let total = segments.last().unwrap();
    assert!(total["name"].as_str().unwrap().starts_with("total"));
    assert!(segments.iter().all(|s| p50(s) <= p50(total)), "no step longer than the tick");
    let bad = run(
        "lashctl profile",
        Command::new(bin("lashctl")).arg("profile").arg(dir.join("nothing-here")),
        LONG,
    );
    assert_eq!(code(&bad.status), 2);
    assert!(String::from_utf8_lossy(&bad.stderr).contains("nothing-here"));
}

/// A launch stopped by SIGINT or SIGTERM exits 130 or 143, says that it kept the partial
/// trace, and leaves nothing behind — also when its parent is a background job of a
/// non-interactive shell, which starts it with SIGINT ignored (a bash launcher could not
/// even trap it there).
#[test]
fn sigint_and_sigterm_stop_a_launch_with_130_and_143_from_a_foreground_or_background_parent() {
    for (parent, signal, expected) in [
        ("foreground", libc::SIGTERM, 143),
        ("background", libc::SIGINT, 130),
        ("background", libc::SIGTERM, 143),
    ] {
        let test = format!("sig-{parent}-{signal}");
        let ns = namespace(&test);
        let dir = scratch(&test);
        let launcher = launch(&ns, &dir, &["--clock", "lockstep", "--duration", "0"]);
        let mut cmd = if parent == "background" {
            // `sh -c 'cmd &'` ignores SIGINT in the job; exec keeps the pid ours.
            let mut sh = Command::new("sh");
            sh.arg("-c").arg("trap '' INT; exec \"$0\" \"$@\"").arg(launcher.get_program());
            sh.args(launcher.get_args())
                .envs(launcher.get_envs().filter_map(|(k, v)| Some((k, v?))));
            sh
        } else {
            launcher
        };
        cmd.process_group(0);
        let p = Proc::spawn("launch.sh", &mut cmd);
        let trace = dir.join("trace.csv");
        let running = eventually(Duration::from_secs(90), || {
            std::fs::read_to_string(&trace).is_ok_and(|t| t.lines().count() > 200)
        });
        if !running {
            p.signal_group(libc::SIGKILL);
            remove_iceoryx_files(&ns);
            panic!("{parent}: the loop did not start");
        }
        // The signal to the launcher alone: it stops the others itself.
        p.signal(signal);
        let out = p.wait(Duration::from_secs(30));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(code(&out.status), expected, "{parent} {signal}: {err}");
        assert!(err.contains("partial trace in"), "{parent} {signal}: {err}");
        assert!(
            eventually(Duration::from_secs(5), || processes_mentioning(&ns).is_empty()),
            "{parent} {signal}: processes left: {:?}",
            processes_mentioning(&ns)
        );
        assert!(iceoryx_files(&ns).is_empty(), "{parent}: left {:?}", iceoryx_files(&ns));
        let text = std::fs::read_to_string(&trace).unwrap();
        assert!(text.lines().count() > 200 && text.ends_with('\n'), "{parent}: the trace is kept");
    }
}

#[test]
fn killing_the_supervisor_makes_the_others_exit_with_a_message() {
    let ns = namespace("kill");
    let dir = scratch("kill");
    let cfg = endless_config(&dir);
    let mut procs = start_loop(&ns, &cfg);
    let (_, plant) = procs.pop().unwrap();
    let (_, mut supervisor) = procs.pop().unwrap();
    let mut procs: Vec<_> = procs
        .into_iter()
        .map(|(n, p)| (n, p, if n == "reference" { "plant" } else { "supervisor" }))
        .collect();
    procs.insert(0, ("plant", plant, "supervisor"));
    assert_ticks_past(&ns, 500);
    assert!(supervisor.running(), "the loop should be running");
    supervisor.signal(libc::SIGKILL);

    for (name, p, peer) in procs {
        let out = p.wait(Duration::from_secs(10));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(code(&out.status), 1, "{name} should fail; stderr:\n{err}");
        assert!(
            err.contains(&format!("the {peer} is gone")),
            "{name} should name the lost peer; stderr:\n{err}"
        );
    }
    assert!(
        eventually(Duration::from_secs(5), || only_node_counter_left(&ns).is_empty()),
        "stale resources of the killed supervisor were not removed: {:?}",
        only_node_counter_left(&ns)
    );
    remove_iceoryx_files(&ns);
}

#[test]
fn a_config_key_of_the_wrong_type_exits_2_naming_the_key_in_every_process() {
    let dir = scratch("badcfg");
    let cfg = dir.join("bad.toml");
    std::fs::write(&cfg, "[plant]\nbacklash_rad = \"wide\"\n").unwrap();
    let ns = namespace("badcfg");
    let cases: [(&str, &[&str]); 5] = [
        ("plant-proc", &[]),
        ("supervisor-proc", &[]),
        ("reference-proc", &[]),
        ("controller-proc", &["--slot", "contact"]),
        ("lashctl", &["sim"]),
    ];
    for (exe, args) in cases {
        let mut c = Command::new(bin(exe));
        c.args(args).args(["--config"]).arg(&cfg);
        if exe != "lashctl" {
            c.args(["--namespace", &ns]);
        }
        let out = run(exe, &mut c, LONG);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(code(&out.status), 2, "{exe}: {err}");
        assert!(err.contains("backlash_rad"), "{exe} should name the key: {err}");
    }
    assert!(iceoryx_files(&ns).is_empty(), "bad input must not create iceoryx2 resources");
}

/// Starts the five loop processes of an endless lockstep run in `ns`.
fn start_loop(ns: &str, cfg: &std::path::Path) -> Vec<(&'static str, Proc)> {
    let spawn = |name: &'static str, exe: &str, args: &[&str]| {
        let mut c = Command::new(bin(exe));
        c.args(["--namespace", ns, "--config"]).arg(cfg).args(args);
        (name, Proc::spawn(name, &mut c))
    };
    vec![
        spawn("contact", "controller-proc", &["--slot", "contact"]),
        spawn("backlash", "controller-proc", &["--slot", "backlash"]),
        spawn("reference", "reference-proc", &[]),
        spawn("supervisor", "supervisor-proc", &[]),
        spawn("plant", "plant-proc", &["--clock", "lockstep"]),
    ]
}

/// `lashctl status --json` of the loop in `ns` (null when no supervisor answers).
fn status(ns: &str) -> serde_json::Value {
    let out = run(
        "lashctl status",
        Command::new(bin("lashctl")).args(["status", "--json", "--namespace", ns]),
        LONG,
    );
    serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap_or_default()
}

/// Waits until the supervisor in `ns` reports a tick past `n`.
fn assert_ticks_past(ns: &str, n: u64) {
    let ticking = eventually(LONG, || status(ns)["tick"].as_u64().is_some_and(|t| t > n));
    assert!(ticking, "the loop did not tick past {n}: {}", status(ns));
}

fn endless_config(dir: &std::path::Path) -> std::path::PathBuf {
    let cfg = dir.join("run.toml");
    let s = run(
        "lashctl scenario",
        Command::new(bin("lashctl")).args(["scenario", "--duration", "0", "--out"]).arg(&cfg),
        LONG,
    );
    assert_eq!(code(&s.status), 0);
    cfg
}

#[test]
fn killing_the_plant_makes_the_others_exit_with_a_message() {
    let ns = namespace("killplant");
    let dir = scratch("killplant");
    let cfg = endless_config(&dir);
    let mut procs = start_loop(&ns, &cfg);
    assert_ticks_past(&ns, 500);
    let (_, plant) = procs.pop().unwrap();
    plant.signal(libc::SIGKILL);
    plant.wait(Duration::from_secs(5));
    for (name, p) in procs {
        let out = p.wait(Duration::from_secs(10));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(code(&out.status), 1, "{name} should fail; stderr:\n{err}");
        assert!(err.contains("is gone"), "{name} should name the lost peer; stderr:\n{err}");
    }
    remove_iceoryx_files(&ns);
}

#[test]
fn a_loop_restarts_cleanly_in_the_namespace_of_a_crashed_one() {
    let ns = namespace("restart");
    let dir = scratch("restart");
    let cfg = endless_config(&dir);
    let procs = start_loop(&ns, &cfg);
    assert_ticks_past(&ns, 500);
    for (_, p) in &procs {
        p.signal(libc::SIGKILL);
    }
    for (_, p) in procs {
        p.wait(Duration::from_secs(5));
    }
    assert!(!only_node_counter_left(&ns).is_empty(), "a crash leaves stale resources behind");
    let out =
        run("launch.sh", &mut launch(&ns, &dir, &["--clock", "lockstep", "--duration", "1"]), LONG);
    assert_eq!(code(&out.status), 0, "restart failed:\n{}", String::from_utf8_lossy(&out.stderr));
    let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    assert_eq!(trace.lines().count(), 1001);
    assert!(
        iceoryx_files(&ns).is_empty(),
        "leftovers after the clean run: {:?}",
        iceoryx_files(&ns)
    );
}

#[test]
fn killing_the_only_backlash_controller_fails_over_to_the_fallback_and_the_loop_goes_on() {
    let ns = namespace("killctl");
    let dir = scratch("killctl");
    let cfg = endless_config(&dir);
    let mut procs = start_loop(&ns, &cfg);
    assert_ticks_past(&ns, 500);
    let (_, backlash) = procs.remove(1);
    backlash.signal(libc::SIGKILL);
    backlash.wait(Duration::from_secs(5));
    let status = || status(&ns);
    assert!(
        eventually(Duration::from_secs(10), || status()["active"]["backlash"] == "fallback"),
        "the supervisor should fail over: {}",
        status()
    );
    let t0 = status()["tick"].as_u64().unwrap();
    assert_ticks_past(&ns, t0 + 100); // the loop goes on
    assert_eq!(status()["failovers"], 1);
    for (name, mut p) in procs {
        assert!(p.running(), "{name} should still run");
        p.signal(libc::SIGTERM);
        let out = p.wait(Duration::from_secs(10));
        assert!(
            matches!(code(&out.status), 0 | 1),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    remove_iceoryx_files(&ns);
}

#[test]
fn launch_reports_bad_input_with_exit_2_and_a_process_that_fails_at_start() {
    let ns = namespace("badlaunch");
    let dir = scratch("badlaunch");
    let out = run("launch.sh", &mut launch(&ns, &dir, &["--freq", "NaN"]), LONG);
    assert_eq!(code(&out.status), 2, "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("frequency_hz"));
    let out = run("launch.sh", &mut launch("bad ns", &dir, &[]), LONG);
    assert_eq!(code(&out.status), 2);
    assert!(processes_mentioning(&ns).is_empty());
}

/// A bad flag never deletes the results already in --out: every flag is checked before
/// DIR is touched, and a start that fails before its first tick gives
/// the previous results back, its own logs in DIR/failed-start/.
#[test]
fn a_bad_flag_or_a_failed_start_never_deletes_the_results_already_in_out() {
    let ns = namespace("keepresults");
    let dir = scratch("keepresults");
    let out =
        run("launch.sh", &mut launch(&ns, &dir, &["--clock", "lockstep", "--duration", "1"]), LONG);
    assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stderr));
    let files = ["trace.csv", "metrics.json", "events.csv", "run.toml", "logs/plant.log"];
    let snapshot =
        || -> Vec<Vec<u8>> { files.iter().map(|f| std::fs::read(dir.join(f)).unwrap()).collect() };
    let before = snapshot();
    for (args, named) in [
        (&["--duration", "-1"][..], "duration"),
        (&["--rate", "abc"][..], "abc"),
        (&["--fifo", "200"][..], "200"),
        (&["--wait", "sometimes"][..], "sometimes"),
        (&["--spin-us", "-3"][..], "-3"),
        (&["--cpus", "99"][..], "99"),
        (&["--no-such-flag"][..], "--no-such-flag"),
    ] {
        let out = run("launch.sh", &mut launch(&ns, &dir, args), LONG);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(code(&out.status), 2, "{args:?}: {err}");
        assert!(err.contains(named), "{args:?}: {err}");
        assert_eq!(snapshot(), before, "{args:?} changed the results in --out");
    }
    // --cpus names the CPUs that exist.
    let out = run("launch.sh", &mut launch(&ns, &dir, &["--cpus", "99"]), LONG);
    assert!(String::from_utf8_lossy(&out.stderr).contains("this machine has CPUs"));
    // A start that fails (the plant exits at once): exit 1, the results back, this start's
    // logs beside them.
    let out = run(
        "launch.sh",
        &mut launch(&ns, &dir, &["--clock", "lockstep", "--plant", "false"]),
        LONG,
    );
    assert_eq!(code(&out.status), 1, "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(snapshot(), before, "a failed start changed the results in --out");
    assert!(dir.join("failed-start/logs/plant.log").exists());
    assert!(!dir.join(".previous-run").exists());
    assert!(processes_mentioning(&ns).is_empty());
    // A run that starts replaces them.
    let out = run(
        "launch.sh",
        &mut launch(&ns, &dir, &["--clock", "lockstep", "--duration", "1", "--freq", "0.5"]),
        LONG,
    );
    assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stderr));
    assert_ne!(snapshot()[0], before[0], "the new run's trace");
    assert!(!dir.join(".previous-run").exists());
    assert!(iceoryx_files(&ns).is_empty(), "left: {:?}", iceoryx_files(&ns));
}

/// A `--plant` command that runs but never publishes (here a script that sleeps) ends the
/// start after `--start-timeout` with a message naming the command: exit 1, its process
/// stopped, no file of the namespace left. Before, `lashctl up` waited for ever in
/// silence.
#[test]
fn a_plant_command_that_never_publishes_ends_the_start_after_its_timeout_naming_it() {
    let (ns, dir) = (namespace("mute-plant"), scratch("mute-plant"));
    let script = dir.join("mute-plant.sh");
    std::fs::write(&script, "#!/bin/sh\nexec sleep 1000\n").unwrap();
    std::fs::set_permissions(&script, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let out = run(
        "lashctl up",
        Command::new(bin("lashctl"))
            .args(["up", "--duration", "2", "--start-timeout", "3", "--namespace", &ns])
            .arg("--plant")
            .arg(&script)
            .arg("--out")
            .arg(dir.join("out")),
        Duration::from_secs(60),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(code(&out.status), 1, "{err}");
    assert!(err.contains("no tick in 3 s") && err.contains("mute-plant.sh"), "{err}");
    assert!(processes_mentioning(&ns).is_empty(), "{:?}", processes_mentioning(&ns));
    assert!(
        eventually(Duration::from_secs(5), || processes_mentioning("mute-plant.sh").is_empty()),
        "the plant command still runs"
    );
    assert!(iceoryx_files(&ns).is_empty(), "{:?}", iceoryx_files(&ns));
}
