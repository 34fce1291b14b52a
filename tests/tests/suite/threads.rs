//! The loop's five `run` functions on threads of this test process
//! (`lashless_tests::threads`), in lockstep, against the in-process simulation: the same
//! rows bit for bit and the same events, for scenarios that exercise every part of the
//! loop, with no process started.

use lashless::analysis::sim::simulate;
use lashless::config::{Config, OPTIONS, Overrides};
use lashless_tests::{iceoryx_files, namespace, threads};

/// The nominal scenario for 3 s with `options` (flag, value) on top.
fn config(options: &[(&str, &str)]) -> Config {
    let mut o = Overrides::default();
    for (flag, value) in [("duration", "3")].iter().chain(options) {
        let spec = OPTIONS.iter().find(|s| s.flag == *flag).expect("a scenario option");
        spec.set(&mut o, value).expect("a valid value");
    }
    lashless::config::resolve(None, None, &o).expect("a valid scenario")
}

#[test]
fn on_threads_the_lockstep_loop_is_the_simulation_bit_for_bit() {
    bit_for_bit("threads", threads::lockstep);
}

/// `--inline-controllers`: the same laws inside the supervisor, two hops a tick; the
/// same rows and events as the simulator.
#[test]
fn with_inline_controllers_the_lockstep_loop_is_the_simulation_bit_for_bit() {
    bit_for_bit("inline", threads::lockstep_inline);
}

fn bit_for_bit(shape: &str, run: fn(&Config, &str) -> Result<threads::Run, String>) {
    let cases: [(&str, &[(&str, &str)]); 5] = [
        ("nominal", &[]),
        ("paper", &[("compensation", "paper")]),
        ("1hz", &[("freq", "1")]),
        (
            "gap",
            &[("backlash", "0.08"), ("backlash-drift-to", "0.09"), ("encoder-counts", "131072")],
        ),
        ("sensing", &[("sensor-delay", "2"), ("encoder-noise", "2e-5"), ("noise-seed", "7")]),
    ];
    for (tag, options) in cases {
        let cfg = config(options);
        let ns = namespace(&format!("{shape}-{tag}"));
        let run = run(&cfg, &ns).unwrap_or_else(|e| panic!("{shape} {tag}: {e}"));
        let sim = simulate(&cfg).expect("the simulation runs");
        assert_eq!(run.rows.len(), sim.rows.len(), "{tag}: ticks");
        if let Some((a, b)) = run.rows.iter().zip(&sim.rows).find(|(a, b)| a != b) {
            panic!("{tag}: tick {} differs:\n threads: {a:?}\n sim:     {b:?}", a.tick);
        }
        assert_eq!(run.events, sim.events, "{tag}: events");
        let _ = lashless::io::ipc::cleanup_namespace(&ns);
        assert!(iceoryx_files(&ns).is_empty(), "{tag}: left {:?}", iceoryx_files(&ns));
    }
}
