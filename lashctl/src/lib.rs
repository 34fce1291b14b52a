//! lashctl: the operator tool. This file only wires the subcommands of [`cli`] to the
//! modules that do them; `main.rs` parses, starts logging, installs the stop flag and
//! maps the outcome to an exit code.
//!
//! # Layout
//!
//! Dependencies point down this list; no module imports from one above it.
//!
//! - [`cli`] — the command line (clap).
//! - [`offline`] — runs in one process: `sim`, `sweep`, `figures`, `design`,
//!   `replay-plant`, `scenario`, `metrics`, `plot`, `tune`.
//! - [`live`] — monitors of a running loop and the bridge: `record`, `echo`, `monitor`,
//!   `foxglove`, `bridge`.
//! - [`ops`] — the process set and its operation: `up`, `swap`, `status`,
//!   `check-driver`, `identify`, `cleanup`.
//! - [`common`] — what those share: the scenario arguments, MCAP, plots, output.

pub mod cli;
pub mod common;
pub mod live;
pub mod offline;
pub mod ops;

use std::sync::atomic::AtomicBool;

use lashless_process::runtime::RunError;

use crate::cli::{Cli, Command};
use crate::live::{bridge, echo, foxglove, monitor, record};
use crate::offline::{design, figures, replay, sim, sweep, trace, tune};
use crate::ops::cleanup::{cleanup, tidy};
use crate::ops::{check_driver, command, identify, up};

/// Runs one lashctl command.
pub fn run(cli: Cli, stop: &AtomicBool) -> Result<(), RunError> {
    match cli.command {
        Command::Figures { out, config } => figures::command(&out, config.as_deref()),
        Command::Sim { scenario, out, json, plot, events, misses } => {
            sim::run(&scenario, out.as_deref(), json, plot.as_deref(), events.as_deref(), &misses)
        }
        Command::Sweep { compensations, params, scenario, out, json, jobs } => {
            sweep::command(&params, compensations.as_deref(), &scenario, &out, json, jobs)
        }
        Command::ReplayPlant { torque, out, backlash, substeps, config } => {
            replay::run(&torque, &out, backlash, substeps, config.as_deref())
        }
        Command::Design { config, json, plot } => {
            design::run(config.as_deref(), json, plot.as_deref())
        }
        Command::Scenario { scenario, out } => sim::print_scenario(&scenario, out.as_deref()),
        Command::Foxglove { namespace, host, port, max_rate, allow_origin, scenario } => {
            let cfg = common::scenario::config(&scenario)?;
            let opts = foxglove::FoxgloveOptions {
                namespace,
                host,
                port,
                max_rate_hz: max_rate,
                allow_origins: allow_origin,
                period_s: cfg.timing.period_s,
            };
            tidy(&opts.namespace, foxglove::run(&opts, stop))
        }
        Command::Record {
            namespace,
            scenario,
            out,
            mcap,
            metrics,
            events,
            ready_file,
            max_seconds,
            allow_gaps,
            strict,
            zenoh,
        } => {
            let opts = record::RecordOptions {
                namespace,
                out,
                mcap,
                metrics,
                events,
                ready_file,
                max_seconds,
                duration_s: scenario.options.overrides.duration_s.filter(|&d| d != 0.0),
                allow_gaps,
                strict,
                zenoh,
            };
            record::command(&scenario, &opts, stop)
        }
        // With no loop running, a command leaves no iceoryx2 node counter behind.
        Command::Swap { namespace, slot, to, json } => {
            tidy(&namespace, command::swap(&namespace, &slot, &to, json))
        }
        Command::Status { namespace, json } => tidy(&namespace, command::status(&namespace, json)),
        Command::Cleanup { namespace } => cleanup(&namespace),
        Command::Up(args) => up::run(&args, stop),
        Command::WireLayout => {
            print!("{}", lashless::io::topics::layout_markdown());
            Ok(())
        }
        Command::Echo { topic, namespace, count, json, zenoh } => {
            echo::run(&echo::EchoOptions { namespace, topic, count, json, zenoh }, stop)
        }
        Command::Monitor { namespace, window, zenoh } => {
            monitor::run(&namespace, window, zenoh.as_deref(), stop)
        }
        Command::CheckDriver {
            namespace,
            clock,
            rate,
            duration,
            torque,
            config,
            wait_first,
            json,
        } => check_driver::command(
            check_driver::Expect { namespace, clock, rate, duration, torque, wait_first },
            config.as_deref(),
            json,
            stop,
        ),
        Command::Tune { model, out, json, jobs } => {
            tune::command(&tune::TuneArgs { model, out, json, jobs }, stop)
        }
        Command::Identify {
            file,
            namespace,
            clock,
            rate,
            torque,
            duration,
            travel,
            max_speed,
            wait_first,
            out,
            json,
        } => identify::command(
            &identify::IdentifyArgs {
                file,
                namespace,
                clock,
                rate_hz: rate,
                torque_nm: torque,
                duration_s: duration,
                travel_rad: travel,
                max_speed_rad_s: max_speed,
                wait_first_s: wait_first,
                out,
                json,
            },
            stop,
        ),
        Command::Bridge { namespace, listen, connect, insecure } => {
            bridge::bridge(&bridge::BridgeOptions { namespace, listen, connect, insecure }, stop)
        }
        Command::Plot { file, out, config, backlash } => trace::plot(&file, &out, config, backlash),
        Command::Metrics { trace: path, scenario } => trace::metrics(&path, &scenario),
        Command::Profile { dir, json } => {
            let segments =
                lashless::analysis::profile::timeline(&dir).map_err(RunError::BadInput)?;
            if json {
                let text = serde_json::to_string_pretty(&segments)
                    .map_err(|e| RunError::Runtime(format!("the timeline as JSON: {e}")))?;
                crate::common::output::out!("{text}");
            } else {
                print!("{}", lashless::analysis::profile::markdown(&segments));
            }
            Ok(())
        }
    }
}
