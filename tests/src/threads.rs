//! The loop's processes as threads of the test process: each process crate's
//! `run(cfg, opts, clock, stop)` on a thread of its own, over iceoryx2 in the test's own
//! namespace, exactly the functions the binaries call after parsing their command line,
//! and an observer thread that joins every tick from `sensor`, `cycle` and `actuator`
//! as the recorder does and keeps the `events`. A lockstep logic test so costs no process
//! start and no launcher; the launcher, the binaries' command lines and their exits keep
//! their own multi-process tests.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use lashless::analysis::trace::TraceRow;
use lashless::config::Config;
use lashless::io::ipc::{self, RECORDER_BUFFER, WaitStrategy};
use lashless::io::topics;
use lashless::wire::{
    ActuatorSample, CycleSample, EventSample, FLAG_END_OF_RUN, SensorSample, Slot,
};
use lashless_process::args::ClockMode;
use lashless_process::runtime::SystemClock;

/// What a lockstep run on threads produced.
#[derive(Debug, Clone)]
pub struct Run {
    /// One row per tick, joined as the recorder joins them.
    pub rows: Vec<TraceRow>,
    /// The supervisor's events, in order.
    pub events: Vec<EventSample>,
}

/// What the observer collected, by tick.
#[derive(Debug, Default)]
struct Seen {
    sensor: BTreeMap<u64, SensorSample>,
    cycle: BTreeMap<u64, CycleSample>,
    actuator: BTreeMap<u64, ActuatorSample>,
    events: Vec<EventSample>,
    ended: bool,
}

fn observe(ns: &str, up: &AtomicBool, stop: &AtomicBool) -> Result<Seen, String> {
    fn e(what: &'static str) -> impl Fn(ipc::IpcError) -> String {
        move |err| format!("observer: {what}: {err}")
    }
    let ep = ipc::Endpoint::open(ns, "threads-observer").map_err(e("node"))?;
    let sensor = ep.topic::<topics::Sensor>().map_err(e("sensor"))?;
    let sensor = sensor.receiver(RECORDER_BUFFER).map_err(e("sensor"))?;
    let cycle = ep.topic::<topics::Cycle>().map_err(e("cycle"))?;
    let cycle = cycle.receiver(RECORDER_BUFFER).map_err(e("cycle"))?;
    let actuator = ep.topic::<topics::Actuator>().map_err(e("actuator"))?;
    let actuator = actuator.receiver(RECORDER_BUFFER).map_err(e("actuator"))?;
    let events = ep.topic::<topics::Events>().map_err(e("events"))?;
    let events = events.receiver(RECORDER_BUFFER).map_err(e("events"))?;
    up.store(true, Ordering::SeqCst);
    let mut seen = Seen::default();
    // The observer is no loop member and the loop never waits for it: it polls, and once
    // stopped (every member has returned) drains what is queued one last time.
    loop {
        let last = stopped(stop);
        let mut any = false;
        while let Some(s) = sensor.try_recv().map_err(e("sensor"))? {
            seen.ended |= s.flags & FLAG_END_OF_RUN != 0;
            seen.sensor.insert(s.tick, s);
            any = true;
        }
        while let Some(c) = cycle.try_recv().map_err(e("cycle"))? {
            seen.cycle.insert(c.tick, c);
            any = true;
        }
        while let Some(a) = actuator.try_recv().map_err(e("actuator"))? {
            seen.actuator.insert(a.tick, a);
            any = true;
        }
        while let Some(ev) = events.try_recv().map_err(e("events"))? {
            seen.events.push(ev);
            any = true;
        }
        if last {
            return Ok(seen);
        }
        if !any {
            std::thread::sleep(Duration::from_micros(200));
        }
    }
}

fn stopped(stop: &AtomicBool) -> bool {
    stop.load(Ordering::SeqCst)
}

type Member = (&'static str, JoinHandle<Result<(), String>>);

fn member(name: &'static str, f: impl FnOnce() -> Result<(), String> + Send + 'static) -> Member {
    (name, std::thread::spawn(f))
}

/// Runs `cfg` (with a duration) in lockstep as five threads in namespace `ns` and returns
/// what the observer saw once the plant has ended the run.
pub fn lockstep(cfg: &Config, ns: &str) -> Result<Run, String> {
    run(cfg, ns, false)
}

/// [`lockstep`] with the laws inside the supervisor (`--inline-controllers`): three
/// threads, two hops a tick.
pub fn lockstep_inline(cfg: &Config, ns: &str) -> Result<Run, String> {
    run(cfg, ns, true)
}

fn run(cfg: &Config, ns: &str, inline: bool) -> Result<Run, String> {
    let stop = Arc::new(AtomicBool::new(false));
    let up = Arc::new(AtomicBool::new(false));
    let observer = {
        let (ns, up, stop) = (ns.to_string(), up.clone(), stop.clone());
        std::thread::spawn(move || observe(&ns, &up, &stop))
    };
    while !up.load(Ordering::SeqCst) && !observer.is_finished() {
        std::thread::sleep(Duration::from_millis(1));
    }
    let wait = WaitStrategy::Event;
    let mut members: Vec<Member> = Vec::new();
    for slot in Slot::ALL.into_iter().filter(|_| !inline) {
        let (cfg, stop) = (cfg.clone(), stop.clone());
        let opts = controller_proc::ControllerOptions {
            namespace: ns.into(),
            slot,
            law: None,
            instance: format!("{}-a", slot.name()),
            wait_for_peers: false,
            wait,
        };
        members.push(member(slot.name(), move || {
            let r = controller_proc::run(&cfg, &opts, &SystemClock::default(), &stop);
            r.map(drop).map_err(|e| format!("{e}"))
        }));
    }
    {
        let (cfg, stop) = (cfg.clone(), stop.clone());
        let opts = reference_proc::ReferenceOptions {
            namespace: ns.into(),
            wait_for_peers: false,
            polled: false,
            wait,
        };
        members.push(member("reference", move || {
            let r = reference_proc::run(&cfg, &opts, &SystemClock::default(), &stop);
            r.map(drop).map_err(|e| format!("{e}"))
        }));
    }
    {
        let (cfg, stop) = (cfg.clone(), stop.clone());
        let opts = supervisor_proc::SupervisorOptions {
            namespace: ns.into(),
            contact_instance: "contact-a".into(),
            backlash_instance: "backlash-a".into(),
            realtime: false,
            warm_ticks: 50,
            max_swap_step_nm: 0.5,
            wait,
            inline_controllers: inline,
        };
        members.push(member("supervisor", move || {
            let r = supervisor_proc::run(&cfg, &opts, &SystemClock::default(), &stop);
            r.map(drop).map_err(|e| format!("{e}"))
        }));
    }
    let plant = {
        let (cfg, stop) = (cfg.clone(), stop.clone());
        let opts = plant_proc::PlantOptions {
            namespace: ns.into(),
            clock: ClockMode::Lockstep,
            hold_ticks: None,
            wait,
            misses: Default::default(),
        };
        member("plant", move || {
            let r = plant_proc::run(&cfg, &opts, &SystemClock::default(), &stop);
            r.map(drop).map_err(|e| format!("{e}"))
        })
    };
    let mut errors = Vec::new();
    let ended = plant.1.join().map_err(|_| "the plant thread panicked".to_string())?;
    if let Err(e) = ended {
        errors.push(format!("plant: {e}"));
        stop.store(true, Ordering::SeqCst);
    }
    // The others end on the plant's end of run; the stop flag is for a failed run.
    for (name, h) in members {
        match h.join() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => errors.push(format!("{name}: {e}")),
            Err(_) => errors.push(format!("{name}: panicked")),
        }
    }
    stop.store(true, Ordering::SeqCst);
    let seen = observer.join().map_err(|_| "the observer panicked".to_string())??;
    if !errors.is_empty() {
        return Err(errors.join("; "));
    }
    if !seen.ended {
        return Err("the observer never saw the end of the run".into());
    }
    let rows = seen
        .sensor
        .iter()
        .filter_map(|(k, s)| {
            Some(TraceRow::from_parts(s, seen.cycle.get(k)?, seen.actuator.get(k)?))
        })
        .collect();
    Ok(Run { rows, events: seen.events })
}
