//! The monitors of a running loop: `lashctl echo`, `record`, `monitor` and `plot`,
//! against the real process set on the wall clock (1 kHz), each test in its own namespace.
//! The dashboard runs in a pseudo-terminal of the harness's own (`lashless_tests::pty`).

#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use lashless_tests::live_loop::Loop;
use lashless_tests::pty::{Terminal, gap_estimate, header_tick, sensor_rate};
use lashless_tests::{Proc, bin, code, eventually, iceoryx_files, namespace, root, run, scratch};
use serde_json::Value;

const LONG: Duration = Duration::from_secs(60);

fn ticks_of(csv: &str) -> Vec<u64> {
    csv.lines().skip(1).map(|l| l.split(',').next().unwrap().parse().unwrap()).collect()
}

/// Width and height from a PNG's IHDR chunk (the signature checked).
fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{} is not a PNG", path.display());
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap());
    (be(16), be(20))
}

#[test]
fn record_of_a_realtime_1khz_loop_has_every_tick_of_its_window_and_plots() {
    let lp = Loop::start("record", "5", &[]);
    // Subscribe once the loop runs: the recording window starts mid-run.
    assert!(eventually(Duration::from_secs(30), || lp.status()["tick"].as_u64() > Some(500)));
    let rec = lp.dir.join("rec.csv");
    let metrics = lp.dir.join("rec.json");
    // No --allow-gaps: a tick whose command missed its deadline is a row like any other
    // (flagged), and only samples the recorder itself lost would fail it.
    let out = run(
        "lashctl record",
        lp.lashctl(&["record", "--duration", "2", "--out"])
            .arg(&rec)
            .arg("--metrics")
            .arg(&metrics),
        LONG,
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(code(&out.status), 0, "{stderr}");
    let text = std::fs::read_to_string(&rec).unwrap();
    let recorded = ticks_of(&text);
    let (first, last) = (recorded[0], *recorded.last().unwrap());
    assert!(first > 0, "the recording started mid-run");
    assert_eq!(recorded, (first..first + 2000).collect::<Vec<_>>(), "every tick of 2 s at 1 kHz");
    // flags is column 16 (index 15); FLAG_MISSED = 32.
    let flagged = text
        .lines()
        .skip(1)
        .filter(|l| l.split(',').nth(15).unwrap().parse::<u32>().unwrap() & 32 != 0)
        .count() as u64;
    let m: Value = serde_json::from_str(&std::fs::read_to_string(&metrics).unwrap()).unwrap();
    assert_eq!(m["lost_ticks"], 0, "{m}");
    if flagged > 0 {
        assert!(stderr.contains(&format!("{flagged} of 2000 ticks missed")), "{stderr}");
    }
    let dir = lp.dir.clone();
    lp.finish();
    // launch.sh's own recorder, an independent subscriber, has every tick of the run and
    // flags the same ticks as missed.
    let full_text = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    let full = ticks_of(&full_text);
    assert_eq!(full, (0..full.len() as u64).collect::<Vec<_>>(), "launch.sh's trace is whole");
    let run_metrics: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    let plant_misses = run_metrics["deadline_misses"].as_u64().unwrap();
    let flagged_full = full_text
        .lines()
        .skip(1)
        .filter(|l| l.split(',').nth(15).unwrap().parse::<u32>().unwrap() & 32 != 0)
        .count() as u64;
    eprintln!(
        "window {first}..={last}: {flagged} missed; run: {flagged_full} flagged, {plant_misses} counted by the plant"
    );
    assert_eq!(flagged_full, plant_misses, "every miss the plant counted is a flagged row");
    assert!(flagged <= flagged_full);

    // The recording plots like any trace.
    let png = scratch("record-plot").join("rec.png");
    let out = run(
        "lashctl plot",
        Command::new(bin("lashctl")).arg("plot").arg(&rec).arg("--out").arg(&png),
        LONG,
    );
    assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(png_size(&png), (1600, 1400));
}

#[test]
fn echo_waits_for_a_loop_then_prints_every_topic_with_all_fields_named() {
    let serial = lashless_tests::beside();
    let ns = namespace("echo");
    let dir = scratch("echo");
    // No loop yet: echo says once that it waits, and takes the samples when they come.
    let mut early = Command::new(bin("lashctl"));
    early.args(["echo", "sensor", "--count", "3", "--namespace", &ns]);
    let early = Proc::spawn("lashctl echo (early)", &mut early);
    assert!(eventually(LONG, || early.stderr_now().contains("waiting")), "echo did not wait");
    let lp = Loop::start_serialised(serial, ns, dir, "0", &[]);
    let out = early.wait(LONG);
    assert_eq!(code(&out.status), 0);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.matches("waiting").count(), 1, "{err}");
    assert!(err.contains(&format!("lashless/{}/sensor", lp.ns)), "{err}");
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 3, "{text}");
    assert!(
        lines[0].starts_with("tick=")
            && lines[0].contains(" theta_m=")
            && lines[0].contains(" flags=truth")
    );
    lp.wait_up(2);

    let expect: [(&str, &[&str]); 7] = [
        (
            "sensor",
            &[
                "tick",
                "t",
                "theta_m",
                "theta_l",
                "truth_omega_m",
                "applied_torque",
                "deadline_misses",
                "truth_contact",
                "flags",
            ],
        ),
        ("reference", &["tick", "t", "theta", "d_theta", "dd_theta", "flags"]),
        (
            "cycle",
            &[
                "tick",
                "theta_r",
                "theta_d",
                "a_nominal",
                "a_estimate",
                "a_sigma",
                "flank_negative",
                "flank_positive",
                "mode",
                "direction",
                "active_contact",
                "handover_state_backlash",
            ],
        ),
        ("control/contact", &["tick", "u", "contact_gain", "state", "instance", "slot", "law"]),
        ("control/backlash", &["tick", "u", "contact_gain", "state", "instance", "slot", "law"]),
        (
            "actuator",
            &[
                "tick",
                "torque",
                "contact_instance",
                "backlash_instance",
                "mode",
                "direction",
                "flags",
            ],
        ),
        ("events", &["tick", "value", "kind", "detail"]),
    ];
    for (topic, fields) in expect {
        let n = if topic == "events" { "1" } else { "4" };
        let out = run(
            "lashctl echo",
            &mut lp.lashctl(&["echo", topic, "--count", n, "--json"]),
            Duration::from_secs(30),
        );
        assert_eq!(code(&out.status), 0, "{topic}: {}", String::from_utf8_lossy(&out.stderr));
        let samples: Vec<Value> = String::from_utf8_lossy(&out.stdout)
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(samples.len().to_string(), n, "{topic}");
        for s in &samples {
            for f in fields {
                assert!(s.get(*f).is_some(), "{topic} lacks {f}: {s}");
            }
        }
        match topic {
            "sensor" | "reference" | "cycle" | "actuator" => {
                // A fresh subscriber at 1 kHz: consecutive ticks from a live loop.
                let ticks: Vec<u64> = samples.iter().map(|s| s["tick"].as_u64().unwrap()).collect();
                assert!(
                    ticks[0] > 300 && ticks.windows(2).all(|w| w[1] > w[0]),
                    "{topic}: {ticks:?}"
                );
            }
            "control/contact" => assert_eq!(samples[0]["slot"], "contact"),
            "control/backlash" => assert_eq!(samples[0]["slot"], "backlash"),
            _ => {}
        }
        if topic == "cycle" {
            assert_eq!(samples[0]["a_nominal"], 0.1);
            // The nominal scenario's true gap is the nominal one: the estimate stays
            // near 0.1 rad, its σ small, the flanks ±â around an offset near 0.
            for s in &samples {
                let a = s["a_estimate"].as_f64().filter(|a| a.is_finite());
                assert!(a.is_some_and(|a| (a - 0.1).abs() <= 0.01), "â near 0.1: {s}");
                let sigma = s["a_sigma"].as_f64().filter(|v| v.is_finite());
                assert!(sigma.is_some_and(|v| (0.0..0.01).contains(&v)), "σ of â: {s}");
                let (neg, pos) =
                    (s["flank_negative"].as_f64().unwrap(), s["flank_positive"].as_f64().unwrap());
                assert!((0.5 * (pos - neg) - a.unwrap()).abs() < 1e-12, "flanks ±â: {s}");
                assert!((0.5 * (pos + neg)).abs() < 0.01, "offset near 0: {s}");
            }
            assert!(
                ["contact", "accelerate", "decelerate"]
                    .contains(&samples[0]["mode"].as_str().unwrap())
            );
            assert_eq!(samples[0]["active_contact"], "contact-a");
        }
    }
    // Plain text names every field too.
    let out = run("lashctl echo", &mut lp.lashctl(&["echo", "actuator", "--count", "1"]), LONG);
    let line = String::from_utf8_lossy(&out.stdout);
    for f in [
        "tick=",
        " torque=",
        " contact_instance=contact-a",
        " backlash_instance=backlash-a",
        " mode=",
        " direction=",
        " flags=",
    ] {
        assert!(line.contains(f), "{f} missing in {line}");
    }
    lp.stop();
}

#[test]
fn echo_of_an_unknown_topic_exits_2_naming_it_and_ctrl_c_while_waiting_exits_0_leaving_no_file() {
    let out = run(
        "lashctl echo",
        Command::new(bin("lashctl")).args(["echo", "sensors", "--namespace", "x"]),
        LONG,
    );
    assert_eq!(code(&out.status), 2);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("'sensors'") && err.contains("control/backlash"), "{err}");

    let ns = namespace("echo-wait");
    let mut c = Command::new(bin("lashctl"));
    c.args(["echo", "cycle", "--namespace", &ns]);
    let p = Proc::spawn("lashctl echo", &mut c);
    assert!(eventually(LONG, || p.stderr_now().contains("waiting")), "echo did not wait");
    p.signal(libc::SIGINT);
    let out = p.wait(Duration::from_secs(10));
    assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("waiting"));
    assert!(out.stdout.is_empty());
    assert!(iceoryx_files(&ns).is_empty(), "left: {:?}", iceoryx_files(&ns));
}

#[test]
fn monitor_in_an_80x24_terminal_shows_the_live_loop_pauses_and_quits_cleanly() {
    let lp = Loop::start_beside("monitor", "0", &["--standbys"]);
    lp.wait_up(4);
    // The backlash slot's law as the supervisor names it (the scenario's default).
    let status = lp.status();
    let law = status["instances"]
        .as_array()
        .and_then(|v| v.iter().find(|i| i["name"] == "backlash-a"))
        .and_then(|i| i["law"].as_str())
        .map(str::to_string)
        .unwrap_or_else(|| panic!("no law for backlash-a: {status}"));
    let err = lp.dir.join("monitor.err");
    let mut term = Terminal::spawn(
        Command::new(bin("lashctl"))
            .args(["monitor", "--namespace", &lp.ns])
            .stderr(std::fs::File::create(&err).unwrap()),
        24,
        80,
    );

    let modes = ["contact", "accelerate", "decelerate"];
    let s = term.wait_screen("instances, rates and a mode", Duration::from_secs(20), |s| {
        ["▶ contact-a", "contact-b", "▶ backlash-a", "backlash-b", "warm", "linear", law.as_str()]
            .iter()
            .all(|n| s.contains(n))
            && header_tick(s).is_some()
            && modes.iter().any(|m| s.lines().next().unwrap_or("").contains(m))
            && sensor_rate(s).is_some_and(|hz| hz > 500.0)
    });
    let t1 = header_tick(&s).unwrap();
    // The θd panel names the nominal band and the live gap estimate (nominal scenario:
    // the true gap is the nominal 0.1 rad).
    let s = term.wait_screen("the gap estimate", Duration::from_secs(10), |s| {
        s.contains("±a 0.1") && gap_estimate(s).is_some()
    });
    let a = gap_estimate(&s).unwrap();
    assert!((a - 0.1).abs() <= 0.01, "â = {a} on\n{s}");
    // The tick count grows, and mode changes of the sine reach the event log.
    term.wait_screen(
        &format!("a tick after {t1} and a mode-change event"),
        Duration::from_secs(20),
        |s| {
            header_tick(s).is_some_and(|t2| t2 > t1 + 100)
                && (s.contains("mode contact -> ")
                    || s.contains("mode accelerate -> ")
                    || s.contains("mode decelerate -> "))
        },
    );

    term.send("p");
    term.wait_screen("PAUSED", Duration::from_secs(5), |s| {
        s.lines().next().is_some_and(|h| h.contains("PAUSED"))
    });
    term.send(" ");
    term.wait_screen("LIVE again", Duration::from_secs(5), |s| {
        s.lines().next().is_some_and(|h| h.contains("LIVE"))
    });

    term.send("q");
    let status = term.wait(Duration::from_secs(10)).expect("the monitor quits on q");
    assert!(status.success(), "{status}: {}", std::fs::read_to_string(&err).unwrap_or_default());
    // The terminal is back from the alternate screen: the dashboard is gone.
    assert!(!term.screen().contains("instances (▶ active)"), "{}", term.screen());
    drop(term);
    lp.stop();
}

/// A monitor never holds the loop. Four observers on its topics (three `lashctl echo`
/// and the Python echo), one frozen by SIGSTOP until its queue has overflowed three times
/// over, on a lockstep loop: the plant there waits for every command, so a publisher that
/// waited for the frozen subscriber would stop the loop for good, on a fast machine or a
/// slow one, and what the loop computed is the in-process simulation's bit for bit.
#[test]
fn four_monitors_one_frozen_by_sigstop_neither_hold_nor_change_the_loop() {
    lashless_tests::python::require_python_client(); // before the loop: pip may run
    let lp = Loop::start_lockstep("nodisturb", &[]);
    let tick = || lp.status()["tick"].as_u64();
    assert!(eventually(LONG, || tick().is_some_and(|t| t > 100)), "the loop did not start");
    let echo = |topic: &str| {
        let mut c = Command::new(bin("lashctl"));
        c.args(["echo", topic, "--namespace", &lp.ns, "--json"]);
        Proc::spawn(&format!("echo {topic}"), &mut c)
    };
    let mut python = Command::new(lashless_tests::python::python());
    python
        .arg(root().join("monitors/python/echo.py"))
        .args(["--namespace", &lp.ns, "--topic", "cycle", "--json"])
        .env("PYTHONPATH", lashless_tests::python::python_path(&[]));
    let frozen = echo("actuator");
    let others = [echo("sensor"), echo("events"), Proc::spawn("echo.py cycle", &mut python)];
    // Attached: each has printed a sample (the events topic is quiet: its node is there).
    let attached = eventually(LONG, || {
        [&frozen, &others[0], &others[2]].iter().all(|p| !p.stdout_now().is_empty())
    });
    assert!(attached, "the monitors did not attach: {}", others[2].stderr_now());
    frozen.signal(libc::SIGSTOP); // its queue fills up; the supervisor must not care
    let frozen_at = tick().unwrap();
    let overflowed = 3 * lashless::io::ipc::RECORDER_BUFFER as u64;
    let went_on = eventually(LONG, || tick().is_some_and(|t| t > frozen_at + overflowed));
    assert!(went_on, "the loop stopped at tick {:?} with a frozen monitor", tick());
    frozen.signal(libc::SIGCONT);
    for p in others.into_iter().chain([frozen]) {
        p.signal(libc::SIGINT);
        let out = p.wait(LONG);
        assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stderr));
    }
    let dir = lp.dir.clone();
    let _ = lp.stop_and_read();
    let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    let rows = trace.lines().count() - 1;
    let sim_path = dir.join("sim.csv");
    let seconds = (rows / 1000 + 1).to_string();
    let sim = run(
        "lashctl sim",
        Command::new(bin("lashctl")).args(["sim", "--duration", &seconds, "--out"]).arg(&sim_path),
        LONG,
    );
    assert_eq!(code(&sim.status), 0, "{}", String::from_utf8_lossy(&sim.stderr));
    let sim: Vec<String> =
        std::fs::read_to_string(&sim_path).unwrap().lines().map(Into::into).collect();
    assert_eq!(trace.lines().next(), sim.first().map(String::as_str), "the columns differ");
    for row in trace.lines().skip(1) {
        let tick: usize = row.split(',').next().unwrap().parse().unwrap();
        assert_eq!(Some(row), sim.get(tick + 1).map(String::as_str), "tick {tick} differs");
    }
    assert!(rows as u64 > overflowed, "only {rows} ticks recorded");
}

#[test]
fn monitor_ends_when_its_terminal_hangs_up_and_on_sigterm() {
    let lp = Loop::start_lockstep("monhup", &[]);
    lp.wait_up(2);
    for how in ["hang-up", "SIGTERM"] {
        let mut term = Terminal::spawn(
            // Its complaint that the hung-up terminal cannot be restored is expected.
            Command::new(bin("lashctl"))
                .args(["monitor", "--namespace", &lp.ns])
                .stderr(std::process::Stdio::null()),
            24,
            80,
        );
        term.wait_screen("the dashboard", Duration::from_secs(20), |s| s.contains("instances"));
        let pid = term.pid();
        if how == "hang-up" {
            term.hang_up(); // closes the pty: SIGHUP, then EOF
        } else {
            // SAFETY: kill(2) on the monitor's pid; no memory effects.
            unsafe { libc::kill(pid as i32, libc::SIGTERM) };
        }
        let status = term.wait(Duration::from_secs(5));
        assert!(status.is_some(), "the monitor outlived a {how}");
    }
    lp.stop();
}

#[test]
fn monitor_without_a_terminal_exits_2_saying_so() {
    let out = run(
        "lashctl monitor",
        Command::new(bin("lashctl")).args(["monitor", "--namespace", &namespace("notty")]),
        LONG,
    );
    assert_eq!(code(&out.status), 2);
    assert!(String::from_utf8_lossy(&out.stderr).contains("must be a TTY"));
}

#[test]
fn plot_draws_a_sim_trace_and_names_the_file_and_column_of_bad_input() {
    let dir = scratch("plot");
    let trace = dir.join("sim.csv");
    let out = run(
        "lashctl sim",
        Command::new(bin("lashctl"))
            .args(["sim", "--scenario", "nominal", "--duration", "2", "--out"])
            .arg(&trace),
        LONG,
    );
    assert_eq!(code(&out.status), 0);
    let png = dir.join("sim.png");
    let out = run(
        "lashctl plot",
        Command::new(bin("lashctl"))
            .arg("plot")
            .arg(&trace)
            .arg("--out")
            .arg(&png)
            .args(["--backlash", "0.12"]),
        LONG,
    );
    assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(png_size(&png), (1600, 1400));
    assert!(std::fs::metadata(&png).unwrap().len() > 20_000, "a plot with curves and text");

    let text = std::fs::read_to_string(&trace).unwrap();
    let plot_err = |name: &str, body: &str| {
        let p = dir.join(name);
        std::fs::write(&p, body).unwrap();
        let out = run(
            "lashctl plot",
            Command::new(bin("lashctl")).arg("plot").arg(&p).arg("--out").arg(dir.join("bad.png")),
            LONG,
        );
        assert_eq!(code(&out.status), 2, "{name}");
        assert!(!dir.join("bad.png").exists(), "no picture from bad input");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    // Without the torque column.
    let no_torque: String = text
        .lines()
        .map(|l| {
            let mut c: Vec<&str> = l.split(',').collect();
            c.remove(8);
            c.join(",") + "\n"
        })
        .collect();
    let err = plot_err("no-torque.csv", &no_torque);
    assert!(err.contains("no-torque.csv") && err.contains("`torque`"), "{err}");
    // A non-numeric cell on line 3 in theta_l.
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let mut cells: Vec<&str> = lines[2].split(',').collect();
    cells[4] = "abc";
    lines[2] = cells.join(",");
    let err = plot_err("bad-cell.csv", &(lines.join("\n") + "\n"));
    assert!(
        err.contains("bad-cell.csv line 3") && err.contains("`theta_l`") && err.contains("\"abc\""),
        "{err}"
    );
    // A file that is not there.
    let out = run(
        "lashctl plot",
        Command::new(bin("lashctl")).arg("plot").arg(dir.join("none.csv")).arg("--out").arg(&png),
        LONG,
    );
    assert_eq!(code(&out.status), 2);
    assert!(String::from_utf8_lossy(&out.stderr).contains("none.csv"));
}

/// Reads an MCAP recording with the `mcap` package and prints, per topic, the schema's
/// name and encoding, the message encoding, the message count, the ticks seen, whether
/// every message decodes as a JSON object and whether its log time is its tick's (1 kHz).
const MCAP_PY: &str = r#"
import json, sys
from mcap.reader import make_reader
topics = {}
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    for schema, channel, message in reader.iter_messages():
        t = topics.setdefault(channel.topic, {
            "schema": schema.name, "schema_encoding": schema.encoding,
            "encoding": channel.message_encoding, "count": 0, "ticks": set(),
            "objects": True, "log_time_is_tick_time": True})
        t["count"] += 1
        v = json.loads(message.data)
        t["objects"] &= isinstance(v, dict)
        if "tick" in v:
            t["ticks"].add(int(v["tick"]))
            t["log_time_is_tick_time"] &= message.log_time == int(v["tick"]) * 1_000_000
for t in topics.values():
    t["ticks"] = sorted(t["ticks"])
print(json.dumps(topics))
"#;

#[test]
fn an_mcap_recording_of_a_live_loop_has_every_channel_and_reads_back_in_rust_and_python() {
    lashless_tests::python::require_python_client();
    let lp = Loop::start_beside("mcap", "3", &["--mcap"]);
    let dir = lp.dir.clone();
    lp.finish();
    let mcap = dir.join("run.mcap");
    // The project's reader: the recording's trace is launch.sh's trace.csv, tick for tick.
    let metrics = |file: &Path| {
        let out = run(
            "lashctl metrics",
            Command::new(bin("lashctl")).arg("metrics").arg(file).args(["--duration", "3"]),
            LONG,
        );
        assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stdout).to_string()
    };
    assert_eq!(metrics(&mcap), metrics(&dir.join("trace.csv")));
    let png = dir.join("mcap.png");
    let out = run(
        "lashctl plot",
        Command::new(bin("lashctl")).arg("plot").arg(&mcap).arg("--out").arg(&png),
        LONG,
    );
    assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stderr));
    // The Python `mcap` package: every topic a JSON-schema channel of JSON objects. The
    // plant's samples and the trace rows are there for every tick; the loop's own samples
    // for every tick whose command came in time (a tick the busy machine made the loop
    // miss may have none, and how many there are is the machine's, not the recorder's).
    let out = Command::new(lashless_tests::python::python())
        .args(["-c", MCAP_PY])
        .arg(&mcap)
        .env("PYTHONPATH", lashless_tests::python::python_path(&[]))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let topics: Value = serde_json::from_slice(&out.stdout).unwrap();
    let ticks = 3000;
    let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    let in_time: std::collections::BTreeSet<u64> =
        lashless::analysis::trace::parse_csv(&trace, "trace.csv")
            .unwrap()
            .iter()
            .filter(|r| r.flags & lashless::wire::FLAG_MISSED == 0)
            .map(|r| r.tick)
            .collect();
    for topic in [
        "/sensor",
        "/reference",
        "/cycle",
        "/control/contact",
        "/control/backlash",
        "/actuator",
        "/trace",
    ] {
        let t = &topics[topic];
        assert_eq!(t["schema_encoding"], "jsonschema", "{topic}: {t}");
        assert_eq!(t["encoding"], "json", "{topic}");
        assert_eq!(t["objects"], true, "{topic}");
        assert_eq!(t["log_time_is_tick_time"], true, "{topic}: log time = k·Ts");
        let seen: std::collections::BTreeSet<u64> =
            t["ticks"].as_array().unwrap().iter().filter_map(Value::as_u64).collect();
        if topic == "/sensor" || topic == "/trace" {
            assert_eq!(seen.len(), ticks, "{topic}: every tick");
        } else {
            let absent: Vec<_> = in_time.difference(&seen).take(5).collect();
            assert!(absent.is_empty(), "{topic}: ticks in time but not recorded, e.g. {absent:?}");
        }
    }
    assert_eq!(topics["/trace"]["ticks"].as_array().unwrap().len(), ticks, "every tick joined");
    assert!(topics["/events"]["count"].as_u64() > Some(0), "mode changes are events");
    assert_eq!(topics["/sensor"]["schema"], "lashless.SensorSample");
}

/// A Foxglove WebSocket client: connects with the SDK's subprotocol, takes the
/// advertised channels, subscribes to all, and returns `(topic, log time, JSON)` of the
/// messages received until `enough` holds or 20 s pass.
fn foxglove_messages(
    port: u16,
    enough: impl Fn(&[(String, u64, Value)]) -> bool,
) -> (Vec<Value>, Vec<(String, u64, Value)>) {
    use tungstenite::client::IntoClientRequest;
    let mut request = format!("ws://127.0.0.1:{port}").into_client_request().unwrap();
    request.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let start = std::time::Instant::now();
    let (mut ws, _) = loop {
        match tungstenite::connect(request.clone()) {
            Ok(c) => break c,
            Err(e) if start.elapsed() < Duration::from_secs(20) => {
                let _ = e;
                std::thread::sleep(Duration::from_millis(100));
            }
            Err(e) => panic!("cannot connect to the Foxglove server on port {port}: {e}"),
        }
    };
    if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    }
    let mut channels: Vec<Value> = Vec::new();
    let mut got = Vec::new();
    while start.elapsed() < Duration::from_secs(20) && !enough(&got) {
        match ws.read().unwrap() {
            tungstenite::Message::Text(t) => {
                let v: Value = serde_json::from_str(t.as_str()).unwrap();
                if v["op"] == "advertise" {
                    let new: Vec<Value> = v["channels"].as_array().unwrap().clone();
                    let subs: Vec<Value> = new
                        .iter()
                        .map(|c| serde_json::json!({"id": c["id"], "channelId": c["id"]}))
                        .collect();
                    let msg = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                    ws.send(tungstenite::Message::text(msg.to_string())).unwrap();
                    channels.extend(new);
                }
            }
            tungstenite::Message::Binary(b) if b.first() == Some(&1) => {
                // MessageData: opcode, subscription id (u32 LE), log time (u64 LE), payload.
                let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
                let log_time = u64::from_le_bytes(b[5..13].try_into().unwrap());
                let topic = channels
                    .iter()
                    .find(|c| c["id"].as_u64() == Some(u64::from(sub)))
                    .and_then(|c| c["topic"].as_str())
                    .unwrap_or("?")
                    .to_string();
                got.push((topic, log_time, serde_json::from_slice(&b[13..]).unwrap()));
            }
            _ => {}
        }
    }
    let _ = ws.close(None);
    (channels, got)
}

#[test]
fn the_foxglove_server_advertises_every_topic_with_a_schema_and_streams_decodable_samples() {
    let lp = Loop::start_lockstep("foxglove", &[]);
    lp.wait_up(2);
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let server = Proc::spawn(
        "lashctl foxglove",
        &mut lp.lashctl(&["foxglove", "--port", &port.to_string(), "--max-rate", "100"]),
    );
    let topics = ["/sensor", "/reference", "/cycle", "/control/contact", "/control/backlash"];
    let (channels, got) = foxglove_messages(port, |got| {
        topics.iter().chain(&["/actuator"]).all(|t| got.iter().filter(|g| g.0 == *t).count() >= 20)
    });
    for topic in topics.iter().chain(&["/actuator", "/events"]) {
        let c = channels.iter().find(|c| c["topic"] == *topic).unwrap_or_else(|| {
            panic!("{topic} not advertised: {channels:?}");
        });
        assert_eq!(c["encoding"], "json", "{c}");
        assert_eq!(c["schemaEncoding"], "jsonschema", "{c}");
        let schema: Value = serde_json::from_str(c["schema"].as_str().unwrap()).unwrap();
        assert_eq!(schema["type"], "object", "{topic}");
    }
    for topic in topics.iter().chain(&["/actuator"]) {
        let mine: Vec<&(String, u64, Value)> = got.iter().filter(|g| g.0 == *topic).collect();
        assert!(mine.len() >= 20, "{topic}: {} messages", mine.len());
        let ticks: Vec<u64> = mine.iter().map(|g| g.2["tick"].as_u64().unwrap()).collect();
        for (g, k) in mine.iter().zip(&ticks) {
            assert_eq!(g.1, k * 1_000_000, "{topic}: log time is the tick's time");
        }
        // --max-rate 100: at most one message per 10 ms of loop time.
        assert!(ticks.windows(2).all(|w| w[1] >= w[0] + 10), "{topic}: {ticks:?}");
    }
    let sensor = got.iter().find(|g| g.0 == "/sensor").unwrap();
    assert!(sensor.2["theta_l"].is_number(), "{}", sensor.2);
    server.signal(libc::SIGINT);
    let out = server.wait(Duration::from_secs(10));
    assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains(&format!("ws://127.0.0.1:{port}")));
    // A port in use: exit 2 naming it.
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let busy_port = busy.local_addr().unwrap().port().to_string();
    let out = run(
        "lashctl foxglove (port in use)",
        &mut lp.lashctl(&["foxglove", "--port", &busy_port]),
        LONG,
    );
    assert_eq!(code(&out.status), 2);
    assert!(String::from_utf8_lossy(&out.stderr).contains(&busy_port));
    lp.stop();
}

/// The status line of the answer to a WebSocket handshake for the Foxglove subprotocol
/// from a page of `origin` (None: no `Origin` header, as native clients send).
fn handshake(port: u16, origin: Option<&str>) -> String {
    use std::io::{Read as _, Write as _};
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let origin = origin.map_or(String::new(), |o| format!("Origin: {o}\r\n"));
    let request = format!(
        "GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
         Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n{origin}\r\n"
    );
    s.write_all(request.as_bytes()).unwrap();
    let mut answer = Vec::new();
    let mut chunk = [0u8; 1024];
    while !answer.windows(4).any(|w| w == b"\r\n\r\n") {
        match s.read(&mut chunk) {
            Ok(0) | Err(_) => break,
            Ok(n) => answer.extend_from_slice(&chunk[..n]),
        }
    }
    String::from_utf8_lossy(&answer).lines().next().unwrap_or_default().to_string()
}

/// A web page of a foreign origin cannot open the Foxglove server's WebSocket (a page
/// the user visits could otherwise read the live loop): 403. Native clients (no
/// `Origin`), Foxglove's web app, this machine's pages and each `--allow-origin` get the
/// upgrade (101), through the door to the SDK's server.
#[test]
fn the_foxglove_server_refuses_web_pages_of_foreign_origins() {
    let ns = namespace("foxglove-origin");
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let server = Proc::spawn(
        "lashctl foxglove",
        Command::new(bin("lashctl")).args([
            "foxglove",
            "--namespace",
            &ns,
            "--port",
            &port.to_string(),
            "--allow-origin",
            "https://plots.example.org",
        ]),
    );
    assert!(
        eventually(Duration::from_secs(20), || server.stderr_now().contains("serving namespace")),
        "{}",
        server.stderr_now()
    );
    assert!(handshake(port, Some("http://evil.example")).starts_with("HTTP/1.1 403"));
    assert!(handshake(port, Some("null")).starts_with("HTTP/1.1 403"));
    for origin in [
        None,
        Some("https://app.foxglove.dev"),
        Some("http://localhost:5173"),
        Some("https://plots.example.org"),
    ] {
        let status = handshake(port, origin);
        assert!(status.starts_with("HTTP/1.1 101"), "{origin:?}: {status}");
    }
    server.signal(libc::SIGINT);
    let out = server.wait(Duration::from_secs(10));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(code(&out.status), 0, "{err}");
    assert!(
        err.contains("refused a connection from the web page of origin \"http://evil.example\""),
        "{err}"
    );
    assert!(
        eventually(Duration::from_secs(5), || iceoryx_files(&ns).is_empty()),
        "{:?}",
        iceoryx_files(&ns)
    );
}
