//! Live operation on the wall clock: hot-swap, failover, rejoin, a lost plant.
//! Each test runs the real process set through launch.sh (realtime, 1 kHz, with hot
//! standbys, pinned to one core as a deployment on this 2-core machine would be).

#![allow(clippy::unwrap_used)]

use std::process::Command;
use std::time::Duration;

use lashless_tests::live_loop::Loop;
use lashless_tests::{
    FIFO_PRIORITY, Proc, bin, code, eventually, fifo_permitted, iceoryx_files, namespace,
    processes_mentioning, run, scratch,
};
use serde_json::Value;

const LONG: Duration = Duration::from_secs(120);

/// The realtime set with hot standbys (the harness's [`Loop`], pinned to one core).
struct Live(Loop);

impl std::ops::Deref for Live {
    type Target = Loop;

    fn deref(&self) -> &Loop {
        &self.0
    }
}

impl Live {
    /// A loop for a test that judges its timing: the machine alone.
    fn start(test: &str) -> Live {
        Live::up(Loop::start(test, "0", &["--standbys"]))
    }

    /// A loop for a test no deadline miss can fail: beside other such loops.
    fn start_beside(test: &str) -> Live {
        Live::up(Loop::start_beside(test, "0", &["--standbys"]))
    }

    fn up(lp: Loop) -> Live {
        let live = Live(lp);
        let up = eventually(Duration::from_secs(60), || {
            let s = live.status();
            s["instances"]
                .as_array()
                .is_some_and(|v| v.len() == 4 && v.iter().all(|i| i["warm"] == true))
        });
        assert!(up, "the loop did not come up with four warm instances: {}", live.status());
        live
    }

    /// Waits until the loop is past its start-up (the first traversal from the middle of
    /// the gap, the first events, page faults): the timing claims of these tests are
    /// about a swap or a failover, not about the loop's first 0.1 s on a busy VM.
    fn settle(&self) {
        let settled = eventually(Duration::from_secs(30), || {
            self.status()["tick"].as_u64().is_some_and(|k| k >= 500)
        });
        assert!(settled, "the loop did not reach tick 500: {}", self.status());
    }

    fn lashctl(&self, args: &[&str]) -> (i32, Value, String) {
        let out = run(
            "lashctl",
            Command::new(bin("lashctl")).args(args).args(["--namespace", &self.0.ns]),
            LONG,
        );
        let v = serde_json::from_slice(&out.stdout).unwrap_or_default();
        (code(&out.status), v, String::from_utf8_lossy(&out.stderr).into())
    }

    fn status(&self) -> Value {
        self.lashctl(&["status", "--json"]).1
    }

    fn swap(&self, slot: &str, to: &str) -> (i32, Value) {
        let (rc, v, _) = self.lashctl(&["swap", "--slot", slot, "--to", to, "--json"]);
        (rc, v)
    }

    /// Waits until the supervisor reports a tick past `tick`.
    fn ticks_past(&self, tick: u64) {
        let on = eventually(LONG, || self.status()["tick"].as_u64().is_some_and(|t| t > tick));
        assert!(on, "the loop did not tick past {tick}: {}", self.status());
    }

    /// Whether the supervisor reports `instance` warm (`None`: it does not list it).
    fn warm(&self, instance: &str) -> Option<bool> {
        let status = self.status();
        let i = status["instances"].as_array()?.iter().find(|i| i["name"] == instance)?;
        i["warm"].as_bool()
    }

    fn pid_of(&self, instance: &str) -> u32 {
        let pids = processes_mentioning(&format!("--instance {instance}"));
        pids.into_iter()
            .find(|p| {
                std::fs::read(format!("/proc/{p}/cmdline"))
                    .is_ok_and(|c| String::from_utf8_lossy(&c).contains(&self.0.ns))
            })
            .unwrap()
    }

    /// Stops the set (SIGTERM, exit 143, nothing left) and returns the trace rows and
    /// events.
    fn stop(self) -> (Vec<Vec<String>>, Vec<Vec<String>>) {
        self.0.stop_and_read()
    }
}

/// `lashctl status --json` carries the gap estimate: â, its σ and the nominal a, rad. In
/// the nominal scenario the true half gap is the nominal 0.1 rad, so â stays within 10 %
/// of it.
fn assert_gap_estimate(status: &Value) {
    let num = |k: &str| status[k].as_f64().filter(|v| v.is_finite());
    assert_eq!(num("a_nominal"), Some(0.1), "{status}");
    let a = num("a_estimate");
    assert!(a.is_some_and(|a| (a - 0.1).abs() <= 0.01), "â within 10 % of 0.1: {status}");
    assert!(num("a_sigma").is_some_and(|s| (0.0..0.01).contains(&s)), "σ of â: {status}");
}

fn tick(row: &[String]) -> u64 {
    row[0].parse().unwrap()
}

#[test]
fn swap_during_a_realtime_run_is_bumpless_and_the_new_instance_is_in_charge_from_the_reported_tick()
{
    let live = Live::start("swap");
    live.settle();
    let (rc, reply) = live.swap("contact", "contact-b");
    assert_eq!(rc, 0, "{reply}");
    assert_eq!(reply["accepted"], true);
    assert_eq!(
        (reply["from"].as_str(), reply["to"].as_str()),
        (Some("contact-a"), Some("contact-b"))
    );
    let du = reply["du"].as_f64().unwrap();
    assert!(du.abs() <= 0.5, "|Δu| = {du}");
    let at = reply["tick"].as_u64().unwrap();
    live.ticks_past(at + 200);
    let status = live.status();
    assert_eq!(status["swaps"], 1);
    assert_gap_estimate(&status);
    let (trace, events) = live.stop();
    // contact_instance is column 17 (index 16); flags column 16 (index 15). A tick that
    // a standby or the fallback bridged (FLAG_FALLBACK = 2) is not the active's own, nor
    // one the loop never completed (FLAG_MISSED = 32: its row is filled from the plant).
    let mut own = 0;
    for row in &trace {
        let bridged = row[15].parse::<u32>().unwrap() & (2 | 32) != 0;
        if !bridged {
            let expected = if tick(row) < at { "contact-a" } else { "contact-b" };
            assert_eq!(row[16], expected, "tick {}", tick(row));
            own += 1;
        }
    }
    // Enough ticks were the active's own for the check above to say something; how many
    // the busy machine made miss (1041 of 1184 were the active's beside the suite) is not
    // what this test judges.
    assert!(own * 2 > trace.len(), "most ticks are the active's own: {own} of {}", trace.len());
    assert!(trace.iter().any(|r| tick(r) >= at + 100), "the run went on after the swap");
    assert!(events.iter().any(|e| e[1] == "swap" && tick(e) == at));
    // Bumpless at the motor, whatever the machine did: every tick around the switch is in
    // the trace, and the torque (column 9) steps there no more than on the ticks either
    // side plus the swap bound, unless the mode changes (which steps it by design). A
    // deadline miss there holds the last command, which changes neither.
    let torque = |k: u64| -> Option<(f64, String)> {
        let r = trace.iter().find(|r| tick(r) == k)?;
        Some((r[8].parse().unwrap(), r[9].clone()))
    };
    let around: Vec<(f64, String)> = (at.saturating_sub(2)..=at + 1)
        .map(|k| torque(k).unwrap_or_else(|| panic!("tick {k} at the swap is missing")))
        .collect();
    if around.windows(2).all(|w| w[0].1 == w[1].1) {
        let step = |i: usize| (around[i].0 - around[i - 1].0).abs();
        let (before, at_swap, after) = (step(1), step(2), step(3));
        assert!(
            at_swap <= before.max(after) + 0.5,
            "the torque stepped {at_swap} N·m at the swap (tick {at}), {before} and {after} beside it"
        );
    }
}

/// `--inline-controllers`: contact-a and backlash-a run inside supervisor-proc (no
/// controller-proc of theirs exists), the standbys are processes, and the contact slot is
/// swapped to its standby process and back to the inline instance, each in charge from
/// the reported tick.
#[test]
fn with_inline_controllers_a_slot_swaps_to_a_standby_process_and_back() {
    let live = Live::up(Loop::start_beside("inline", "0", &["--standbys", "--inline-controllers"]));
    let ours = |instance: &str| {
        processes_mentioning(&format!("--instance {instance}")).into_iter().any(|p| {
            std::fs::read(format!("/proc/{p}/cmdline"))
                .is_ok_and(|c| String::from_utf8_lossy(&c).contains(&live.0.ns))
        })
    };
    assert!(!ours("contact-a") && !ours("backlash-a"), "the inline instances are no processes");
    assert!(ours("contact-b") && ours("backlash-b"), "the standbys are processes");
    live.settle();
    let mut at = Vec::new();
    for to in ["contact-b", "contact-a"] {
        let (rc, reply) = live.swap("contact", to);
        assert_eq!((rc, &reply["accepted"]), (0, &Value::Bool(true)), "swap to {to}: {reply}");
        let tick = reply["tick"].as_u64().unwrap();
        live.ticks_past(tick + 200);
        at.push(tick);
    }
    let (trace, events) = live.stop();
    let mut own = 0;
    for row in trace.iter().filter(|r| r[15].parse::<u32>().unwrap() & (2 | 32) == 0) {
        let k = tick(row);
        let expected = if k < at[0] || k >= at[1] { "contact-a" } else { "contact-b" };
        assert_eq!(row[16], expected, "tick {k}");
        own += 1;
    }
    // Enough ticks were the active's own for the check above to say something; how many
    // the busy machine made miss (1041 of 1184 were the active's beside the suite) is not
    // what this test judges.
    assert!(own * 2 > trace.len(), "most ticks are the active's own: {own} of {}", trace.len());
    for k in &at {
        assert!(events.iter().any(|e| e[1] == "swap" && tick(e) == *k), "a swap event at {k}");
    }
}

#[test]
fn swap_is_refused_for_an_unknown_instance_and_for_one_that_is_not_warm() {
    let live = Live::start("refuse");
    let (rc, reply) = live.swap("contact", "nobody");
    assert_eq!(rc, 1);
    assert_eq!(reply["accepted"], false);
    assert!(reply["reason"].as_str().unwrap().contains("unknown instance"), "{reply}");
    // A standby that stopped answering (frozen with SIGSTOP) is no longer warm.
    let pid = live.pid_of("contact-b");
    // SAFETY: kill(2) on a pid we found; no memory effects.
    unsafe { libc::kill(pid as i32, libc::SIGSTOP) };
    let cold = eventually(LONG, || live.warm("contact-b") == Some(false));
    let (rc, reply) = live.swap("contact", "contact-b");
    // SAFETY: as above.
    unsafe { libc::kill(pid as i32, libc::SIGCONT) };
    assert!(cold, "the frozen contact-b stayed warm: {}", live.status());
    assert_eq!(rc, 1, "{reply}");
    assert!(reply["reason"].as_str().unwrap().contains("not warm"), "{reply}");
    assert_eq!(live.status()["active"]["contact"], "contact-a", "nothing switched");
    live.stop();
}

#[test]
fn kill_9_of_the_active_contact_controller_fails_over_to_the_standby_with_finite_limited_torque_and_it_rejoins()
 {
    let live = Live::start("failover");
    live.settle();
    let pid = live.pid_of("contact-a");
    // SAFETY: kill(2) on a pid we found; no memory effects.
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    assert!(
        eventually(Duration::from_secs(10), || live.status()["active"]["contact"] == "contact-b")
    );
    live.ticks_past(live.status()["tick"].as_u64().unwrap_or(0) + 200); // contact-b's turn
    // The restarted instance rejoins as a standby and can be swapped in once warm.
    let cfg = live.dir.join("run.toml");
    let mut c = Command::new(bin("controller-proc"));
    c.args(["--namespace", &live.ns, "--config"]).arg(&cfg).args([
        "--clock",
        "realtime",
        "--slot",
        "contact",
        "--instance",
        "contact-a",
    ]);
    let restarted = Proc::spawn("contact-a again", &mut c);
    let warm = eventually(Duration::from_secs(20), || live.warm("contact-a") == Some(true));
    assert!(warm, "the restarted contact-a did not become warm: {}", live.status());
    let (rc, reply) = live.swap("contact", "contact-a");
    assert_eq!(rc, 0, "{reply}");
    live.ticks_past(reply["tick"].as_u64().unwrap() + 100);
    drop(restarted);
    let (trace, events) = live.stop();
    let failover = events
        .iter()
        .find(|e| e[1] == "failover" && e[2].starts_with("contact: contact-a"))
        .expect("a failover event");
    // From the failover on, contact-b is in charge (until the swap back), possibly after
    // a few ticks of the built-in fallback when contact-b's answer was itself late.
    let first_after = trace.iter().find(|r| tick(r) >= tick(failover)).unwrap();
    assert!(
        matches!(first_after[16].as_str(), "contact-b" | "fallback"),
        "tick {}: {}",
        tick(first_after),
        first_after[16]
    );
    // Within two ticks: the first tick contact-a misses is bridged (standby or fallback
    // output, flagged), the second fails the slot over.
    let last_own = trace
        .iter()
        .filter(|r| tick(r) < tick(failover) && r[16] == "contact-a")
        .map(|r| tick(r))
        .max()
        .unwrap();
    assert!(
        tick(failover) <= last_own + 2,
        "contact-a last answered tick {last_own}, failover at {}",
        tick(failover)
    );
    let zeroed: Vec<_> = events
        .iter()
        .filter(|e| e[1] == "watchdog" && (last_own..=tick(failover) + 1).contains(&tick(e)))
        .collect();
    assert!(zeroed.is_empty(), "the plant's watchdog fired at the failover: {zeroed:?}");
    for r in &trace {
        let torque: f64 = r[8].parse().unwrap();
        assert!(torque.is_finite() && torque.abs() <= 100.0, "tick {}: torque {torque}", tick(r));
    }
    assert!(events.iter().any(|e| e[1] == "swap" && e[2].contains("contact-b -> contact-a")));
}

#[test]
fn killing_the_plant_leaves_the_others_waiting_with_a_message() {
    let live = Live::start_beside("plantgone");
    let pid = processes_mentioning("plant-proc").into_iter().find(|p| {
        std::fs::read(format!("/proc/{p}/cmdline"))
            .is_ok_and(|c| String::from_utf8_lossy(&c).contains(&live.ns))
    });
    // SAFETY: kill(2) on a pid we found; no memory effects.
    unsafe { libc::kill(pid.unwrap() as i32, libc::SIGKILL) };
    let log = live.dir.join("logs/supervisor.log");
    assert!(eventually(Duration::from_secs(10), || {
        std::fs::read_to_string(&log).is_ok_and(|t| t.contains("the plant is gone; waiting"))
    }));
    let controller_log = live.dir.join("logs/reference.log");
    assert!(eventually(Duration::from_secs(10), || {
        std::fs::read_to_string(&controller_log)
            .is_ok_and(|t| t.contains("the plant is gone; waiting"))
    }));
    assert!(live.status()["tick"].is_u64(), "the supervisor still answers");
    // Once per transition: two seconds (ten liveness periods) later the plant is still
    // reported gone once, never back: a watch that re-armed every period would flap.
    std::thread::sleep(Duration::from_secs(2));
    for name in ["supervisor", "reference"] {
        let text = std::fs::read_to_string(live.dir.join(format!("logs/{name}.log"))).unwrap();
        assert_eq!(text.matches("the plant is gone").count(), 1, "{name}:\n{text}");
    }
    let ns = live.ns.clone();
    let out = live.0.terminate();
    assert!(matches!(code(&out.status), 1 | 143), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(eventually(Duration::from_secs(5), || processes_mentioning(&ns).is_empty()));
}

#[test]
fn a_restarted_plant_is_taken_into_the_running_loop_as_a_new_run() {
    let _turn = lashless_tests::beside();
    let ns = namespace("plantback");
    let dir = scratch("plantback");
    let cfg = dir.join("run.toml");
    let out = run(
        "lashctl scenario",
        Command::new(bin("lashctl")).args(["scenario", "--duration", "0", "--out"]).arg(&cfg),
        LONG,
    );
    assert_eq!(code(&out.status), 0);
    // As launch.sh deploys them: SCHED_FIFO where permitted.
    let fifo = fifo_permitted();
    let spawn = |name: &str, exe: &str, args: &[&str]| {
        let mut c = if fifo { Command::new("chrt") } else { Command::new(bin(exe)) };
        if fifo {
            c.args(["-f", FIFO_PRIORITY]).arg(bin(exe));
        }
        c.args(["--namespace", &ns, "--config"]).arg(&cfg).args(["--clock", "realtime"]).args(args);
        Proc::spawn(name, &mut c)
    };
    let status = || -> Value {
        let out = run(
            "lashctl status",
            Command::new(bin("lashctl")).args(["status", "--json", "--namespace", &ns]),
            LONG,
        );
        serde_json::from_slice(&out.stdout).unwrap_or_default()
    };
    let tick = || status()["tick"].as_u64();
    let others = [
        spawn("contact-a", "controller-proc", &["--slot", "contact", "--instance", "contact-a"]),
        spawn("backlash-a", "controller-proc", &["--slot", "backlash", "--instance", "backlash-a"]),
        spawn("reference", "reference-proc", &[]),
        spawn("supervisor", "supervisor-proc", &[]),
    ];
    let plant = spawn("plant", "plant-proc", &[]);
    assert!(eventually(Duration::from_secs(30), || tick().is_some_and(|t| t > 1500)));
    // SAFETY: kill(2) on our own child; no memory effects.
    unsafe { libc::kill(plant.pid() as i32, libc::SIGKILL) };
    drop(plant.wait(Duration::from_secs(5)));
    let noticed = eventually(LONG, || others[3].stderr_now().contains("the plant is gone"));
    assert!(noticed, "the supervisor did not notice: {}", others[3].stderr_now());
    let before = tick().unwrap();
    assert!(before > 1500, "the supervisor still answers with the old run's tick: {before}");
    let plant = spawn("plant again", "plant-proc", &[]);
    // The new run counts from 0 and goes on: the supervisor, the reference and the
    // controllers all took it in (each answers its tick 0 and onwards).
    assert!(
        eventually(Duration::from_secs(20), || tick().is_some_and(|t| t > 300 && t < before)),
        "the restarted plant's run did not get going: {}",
        status()
    );
    let s = status();
    assert_eq!(
        (s["active"]["contact"].as_str(), s["active"]["backlash"].as_str()),
        (Some("contact-a"), Some("backlash-a")),
        "{s}"
    );
    // The new run's estimator started again from the nominal prior.
    assert_gap_estimate(&s);
    plant.signal(libc::SIGINT);
    let plant_out = plant.wait(Duration::from_secs(10));
    assert_eq!(code(&plant_out.status), 0, "{}", String::from_utf8_lossy(&plant_out.stderr));
    let mut logs = String::new();
    for p in others {
        p.signal(libc::SIGINT);
        let o = p.wait(Duration::from_secs(10));
        assert_eq!(code(&o.status), 0, "{}", String::from_utf8_lossy(&o.stderr));
        logs += &String::from_utf8_lossy(&o.stderr);
    }
    assert!(logs.contains("plant restarted at tick 0; new run"), "{logs}");
    assert!(logs.contains("the plant restarted; new run"), "{logs}");
    let _ = Command::new(bin("lashctl")).args(["cleanup", "--namespace", &ns]).output();
    assert!(iceoryx_files(&ns).is_empty(), "left: {:?}", iceoryx_files(&ns));
}

/// One writer per single-writer topic: beside a second supervisor the plant would apply
/// whichever command came first. A second supervisor, plant or reference exits 1 at start
/// naming the one already running, and the loop runs on untouched: no failover, no
/// rejected command.
#[test]
fn a_second_supervisor_plant_or_reference_is_refused_and_the_loop_runs_on() {
    let live = Live::start("rogue");
    live.settle();
    let cfg = live.dir.join("run.toml");
    for (exe, kind, extra) in [
        ("supervisor-proc", "supervisor", &["--torque-limit", "0.001"][..]),
        ("plant-proc", "plant", &[][..]),
        ("reference-proc", "reference", &[][..]),
    ] {
        let mut c = Command::new(bin(exe));
        c.args(["--namespace", &live.ns, "--config"])
            .arg(&cfg)
            .args(["--clock", "realtime"])
            .args(extra);
        let out = run(exe, &mut c, LONG);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(code(&out.status), 1, "{exe}: {err}");
        assert!(err.contains(&format!("another {kind} already runs")), "{exe}: {err}");
    }
    let before = live.status()["tick"].as_u64().unwrap();
    assert!(
        eventually(Duration::from_secs(5), || live.status()["tick"].as_u64() > Some(before + 500))
    );
    let status = live.status();
    assert_eq!(status["failovers"], 0, "{status}");
    let (_trace, events) = live.stop();
    assert!(!events.iter().any(|e| e[1] == "failover"), "{events:?}");
}

/// A controller output under a name the supervisor already bound to another publisher is
/// ignored with an event (an arbiter that took whichever answer came first would let it
/// through). Here a second publisher, in this very test process, answers every `cycle`
/// under the active contact instance's name with 90 N·m: one `rejected` event names the
/// impostor, and no applied torque comes near its 90 N·m.
#[test]
fn a_second_publisher_under_the_active_instance_name_is_ignored_with_one_event() {
    use lashless::io::{ipc, topics};
    use lashless::wire::{ControlSample, Slot, encode_name};
    let live = Live::start("impostor");
    live.settle();
    let ep = ipc::Endpoint::open(&live.ns, "impostor").unwrap();
    let cycle_rx = ep.topic::<topics::Cycle>().unwrap().receiver(ipc::LOOP_BUFFER).unwrap();
    let tx = ep.control_topic(Slot::Contact).unwrap().sender().unwrap();
    let (mut sent, until) = (0u32, std::time::Instant::now() + LONG);
    while sent < 1500 && std::time::Instant::now() < until {
        while let Some(c) = cycle_rx.try_recv().unwrap() {
            let rogue = ControlSample {
                tick: c.tick,
                u: 90.0,
                instance: encode_name("contact-a"),
                ..ControlSample::default()
            };
            tx.send(rogue).unwrap();
            sent += 1;
        }
        std::thread::sleep(Duration::from_micros(200)); // poll: the impostor is no loop member
    }
    drop((tx, cycle_rx, ep));
    assert!(sent >= 1500, "the impostor answered only {sent} cycles");
    // A stall of the busy machine may fail contact-a over to its standby; the impostor,
    // under contact-a's name, never takes the slot either way.
    let status = live.status();
    let active = status["active"]["contact"].as_str().unwrap_or_default().to_string();
    assert!(matches!(active.as_str(), "contact-a" | "contact-b"), "{status}");
    let (trace, events) = live.stop();
    let ignored: Vec<_> = events.iter().filter(|e| e[1] == "rejected").collect();
    assert_eq!(ignored.len(), 1, "{ignored:?}");
    assert!(
        ignored[0][2]
            .contains("control/contact: output of \"contact-a\" ignored: another publisher"),
        "{ignored:?}"
    );
    // trace.csv: tick,t,theta_r,theta_m,theta_l,omega_m,omega_l,shaft_torque,torque,mode, …
    // In contact (mode 0) only the contact slot's output reaches the motor: at most about
    // 12 N·m in this scenario (a landing), against the impostor's 90.
    let worst = trace
        .iter()
        .filter(|r| r[9] == "0")
        .map(|r| r[8].parse::<f64>().unwrap().abs())
        .fold(0.0, f64::max);
    assert!(worst < 50.0, "a contact torque of {worst} N·m: the impostor got through");
}
