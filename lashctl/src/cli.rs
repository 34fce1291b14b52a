//! Command-line surface of lashctl (docs/architecture.md §6).

use std::path::PathBuf;

use clap::{Parser, Subcommand};

use crate::common::scenario::{MissArgs, ScenarioArgs};

/// The Lashless operator tool: simulate, replay the plant, design the contact
/// controller, resolve scenarios, record and evaluate running loops.
#[derive(Debug, Parser)]
#[command(name = "lashctl", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a scenario in one process (the same objects and order as the process set).
    Sim {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Write the per-tick trace here: CSV, or MCAP when the name ends in `.mcap` (the trace rows and the events as JSON-schema channels).
        #[arg(long, value_name = "FILE")]
        out: Option<PathBuf>,
        /// Print the docs/architecture.md §5 metrics as JSON on stdout.
        #[arg(long)]
        json: bool,
        /// Also plot the run (θr/θl, θd with the ±a band, Tm/Ts, mode) to this PNG.
        #[arg(long, value_name = "FILE.png")]
        plot: Option<PathBuf>,
        /// Write the run's events (`tick,kind,detail`, as launch.sh's events.csv) here.
        #[arg(long, value_name = "FILE")]
        events: Option<PathBuf>,
        #[command(flatten)]
        misses: MissArgs,
    },
    /// Reproduce the paper's Figs. 4–11 as PNGs, with DIR/metrics.json and a comparison table DIR/metrics.md, the adaptive strategy on the gaps of Figs. 7–8, the gap-robustness sweep DIR/robustness.png/.md and the frequency sweep DIR/frequency.png/.md.
    Figures {
        /// Output directory.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Base configuration instead of the nominal scenario.
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
    },
    /// Run a grid of in-process simulations in parallel: DIR/sweep.json, DIR/sweep.md and one plot per metric, DIR/<metric>.png.
    ///
    /// The grid is the cartesian product of every --param and the compensations; the
    /// other scenario options set the base of every cell. The first --param is the plots'
    /// horizontal axis. Example:
    ///
    /// `lashctl sweep --param backlash=0.05,0.08,0.1,0.12,0.15,0.2 --compensation none,pi-p,paper,adaptive --out DIR`
    // The scenario's single --compensation is the sweep's list here: the flattened one
    // is moved out of the way (a cell's compensation is the grid's).
    #[command(mut_arg("compensation", |a| a.long("base-compensation").hide(true)))]
    Sweep {
        /// Compensations to run every parameter combination with, comma-separated: none, pi-p, inverse, paper, adaptive [default: all].
        #[arg(long = "compensation", value_name = "KIND,...")]
        compensations: Option<String>,
        /// A scenario option and its values, `NAME=V1,V2,...`; NAME is any scenario option that takes a number (backlash, sensor-delay, freq, rate, …). Repeat for more dimensions.
        #[arg(long = "param", value_name = "NAME=V1,V2,...", required = true)]
        params: Vec<String>,
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Output directory (created if needed).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Also print sweep.json on stdout.
        #[arg(long)]
        json: bool,
        /// Simulations run at once (default: the available parallelism).
        #[arg(long, value_name = "N")]
        jobs: Option<usize>,
    },
    /// Drive the plant open loop with a torque table and write its states.
    ReplayPlant {
        /// Input CSV with header `t,torque`, uniform rows; each torque is held for one row period.
        #[arg(long, value_name = "IN.csv")]
        torque: PathBuf,
        /// Output CSV `t,theta_m,theta_l,omega_m,omega_l,shaft_torque`: the state at the end of each row's period, from rest.
        #[arg(long, value_name = "OUT.csv")]
        out: PathBuf,
        /// True half gap, rad (default: eq. (28)'s 0.1 or the config's).
        #[arg(long, value_name = "RAD", allow_negative_numbers = true)]
        backlash: Option<f64>,
        /// Integrator substeps per row, 1 to 4096 (default 8; edge crossings are located exactly either way).
        #[arg(long, value_name = "N")]
        substeps: Option<u32>,
        /// Run configuration for the plant parameters.
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
    },
    /// Design the contact controller by the Bode method and report its margins.
    Design {
        /// Run configuration (plant, `[contact]` targets, period).
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Print the design and margins as JSON.
        #[arg(long)]
        json: bool,
        /// Also write a Bode plot of plant, controller and loop gain to this PNG.
        #[arg(long, value_name = "FILE.png")]
        plot: Option<PathBuf>,
    },
    /// Print the resolved run configuration (TOML) of a scenario, for `--config`.
    Scenario {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Write it here instead of stdout.
        #[arg(long, value_name = "FILE")]
        out: Option<PathBuf>,
    },
    /// Record a running loop: every tick joined from `sensor`, `cycle` and `actuator`. With `--duration S`, records S seconds of loop time (S/Ts ticks from the first one it sees) and stops; otherwise until the run ends.
    Record {
        /// Loop namespace.
        #[arg(long, default_value = "default")]
        namespace: String,
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// The trace to write: CSV, or, when the name ends in `.mcap`, an MCAP recording of every topic (sensor, reference, cycle, control/*, actuator, events, and the joined trace rows; JSON-schema channels that Foxglove and PlotJuggler open).
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
        /// Also write an MCAP recording of every topic here (with a CSV `--out`).
        #[arg(long, value_name = "FILE")]
        mcap: Option<PathBuf>,
        /// Also write the docs/architecture.md §5 metrics JSON here.
        #[arg(long, value_name = "FILE")]
        metrics: Option<PathBuf>,
        /// Also write `tick,kind,detail` events CSV here.
        #[arg(long, value_name = "FILE")]
        events: Option<PathBuf>,
        /// Create this file once subscribed (launch.sh starts the loop after it appears).
        #[arg(long, value_name = "FILE")]
        ready_file: Option<PathBuf>,
        /// Stop after this many seconds even if the run has not ended (0 = until the end of the run).
        #[arg(long, value_name = "S", default_value_t = 0.0)]
        max_seconds: f64,
        /// Accept ticks whose loop samples the recorder itself lost (its queue overflowed) instead of failing; their rows are filled from the plant's samples. Ticks that missed their deadline never fail the recording: they are in the trace, flagged `missed`.
        #[arg(long)]
        allow_gaps: bool,
        /// Exit 1 when any tick missed its deadline too (the recording is still complete).
        #[arg(long)]
        strict: bool,
        /// Read from a `lashctl bridge` at this zenoh endpoint (tcp/HOST:PORT) instead of this machine's shared memory.
        #[arg(long, value_name = "ENDPOINT")]
        zenoh: Option<String>,
    },
    /// Remove what crashed processes of a namespace left behind (and, when none of its processes runs, iceoryx2's node counter).
    Cleanup {
        /// Loop namespace.
        #[arg(long, default_value = "default")]
        namespace: String,
    },
    /// Ask the supervisor to hand a slot to another instance at the next tick boundary (bumpless, or refused with the reason; exit 1 when refused).
    Swap {
        /// Loop namespace.
        #[arg(long, default_value = "default")]
        namespace: String,
        /// Slot: `contact` or `backlash`.
        #[arg(long, value_parser = ["contact", "backlash"])]
        slot: String,
        /// Target instance (or `fallback`, the supervisor's built-in law).
        #[arg(long, value_name = "NAME")]
        to: String,
        /// Print the reply as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Show the running loop: active and standby instances (warm or not), tick, rate, deadline misses, failovers, swaps, uptime.
    Status {
        /// Loop namespace.
        #[arg(long, default_value = "default")]
        namespace: String,
        /// Print as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Print every sample of one loop topic, one line each with every field named (waits for the loop if none runs; Ctrl-C ends).
    Echo {
        /// The topic.
        topic: lashless::io::topics::TopicId,
        /// Loop namespace.
        #[arg(long, default_value = "default")]
        namespace: String,
        /// Stop after this many samples.
        #[arg(long, value_name = "N")]
        count: Option<u64>,
        /// One JSON object per line (JSON Lines) instead of `name=value` text.
        #[arg(long)]
        json: bool,
        /// Read from a `lashctl bridge` at this zenoh endpoint (tcp/HOST:PORT) instead of this machine's shared memory.
        #[arg(long, value_name = "ENDPOINT")]
        zenoh: Option<String>,
    },
    /// Live terminal dashboard of a running loop: angles, θd with the ±a band, torque, mode timeline, instances, rates, deadline misses, events. Keys: p or space pause, q, Esc or Ctrl-C quit.
    Monitor {
        /// Loop namespace.
        #[arg(long, default_value = "default")]
        namespace: String,
        /// Seconds of history shown.
        #[arg(long, value_name = "S", default_value_t = 10.0, allow_negative_numbers = true)]
        window: f64,
        /// Read from a `lashctl bridge` at this zenoh endpoint (tcp/HOST:PORT) instead of this machine's shared memory.
        #[arg(long, value_name = "ENDPOINT")]
        zenoh: Option<String>,
    },
    /// Tune a run configuration for an identified drive: the contact controller's Bode design on the model with its sensor delay (margins ≥ 45° / 8 dB), then the crossover, direction hysteresis, shaft-torque filter and creep speed chosen by simulating the nominal scenario on a robustness grid around the model (each parameter ±20 %, or its identified 95 % interval where wider) for the best worst case against the targets (landing mean ≤ 0.05, max ≤ 0.1 rad/s, rms ≤ 2e-3 rad). Prints the margins, the grid's median and worst metrics beside the hand settings'. Progress on stderr.
    Tune {
        /// The identified drive (`lashctl identify --out`), or any run configuration.
        #[arg(long, value_name = "FILE.toml")]
        model: PathBuf,
        /// The run configuration to write (`--config` takes it).
        #[arg(long, value_name = "FILE.toml")]
        out: PathBuf,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
        /// Threads for the grid (default: the machine's).
        #[arg(long, value_name = "N")]
        jobs: Option<usize>,
    },
    /// Identify the drive train from data: Jm, Jl, viscous and Coulomb friction on both sides, shaft stiffness and damping, the half gap, the encoder offset, the sensor delay and the encoders' resolution, each with a 95 % interval, written as the `[model]` section `--config` takes. Online (no FILE) it stands in for the loop against a running plant process (start it with the same --duration and clock) and runs its own excitation within --torque: the motor swept back and forth through the gap by PD with a random binary torque on top; it stops with torque zero and exit 1 if the load leaves the --travel window or a speed exceeds --max-speed. Offline it fits a trace CSV or MCAP recording of any run and says what the run does not determine.
    Identify {
        /// A trace CSV or MCAP recording to fit instead of running the excitation.
        file: Option<PathBuf>,
        /// Namespace the plant runs in (online).
        #[arg(long, default_value = "default")]
        namespace: String,
        /// The clock the plant was started with (online).
        #[arg(long, value_enum, default_value_t = lashless_process::args::ClockMode::Lockstep)]
        clock: lashless_process::args::ClockMode,
        /// The plant's rate, Hz.
        #[arg(long, value_name = "HZ", default_value_t = 1000.0, allow_negative_numbers = true)]
        rate: f64,
        /// The largest torque the excitation commands, N·m.
        #[arg(long, value_name = "NM", default_value_t = 20.0, allow_negative_numbers = true)]
        torque: f64,
        /// Loop time of the excitation, s (give the plant the same --duration).
        #[arg(long, value_name = "S", default_value_t = 20.0, allow_negative_numbers = true)]
        duration: f64,
        /// Half-width of the window the load must stay in around where it started, rad (the excitation's stroke is 0.4 of it, at most 1.5 rad).
        #[arg(long, value_name = "RAD", default_value_t = 3.0, allow_negative_numbers = true)]
        travel: f64,
        /// Speed neither body may exceed, rad/s.
        #[arg(long, value_name = "RAD_S", default_value_t = 20.0, allow_negative_numbers = true)]
        max_speed: f64,
        /// How long to wait for the plant's first sample before failing, s.
        #[arg(long, value_name = "S", default_value_t = 10.0, allow_negative_numbers = true)]
        wait_first: f64,
        /// The `[model]` file to write.
        #[arg(long, value_name = "FILE.toml")]
        out: PathBuf,
        /// Print every estimate and interval as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Check a running plant process (plant-proc or a hardware driver) against the plant's contract, clause by clause, standing in for the rest of the loop: answers `sensor` with a scripted torque on `actuator` (+τ, −τ, τ/2, then 0), withholds answers where a clause needs it, prints PASS/FAIL and the measured value per clause. Start the plant first or after, with the same --duration and clock. Exit 0 when every clause passes, 1 when one fails.
    CheckDriver {
        /// Namespace the plant runs in.
        #[arg(long, default_value = "default")]
        namespace: String,
        /// The clock the plant was started with.
        #[arg(long, value_enum, default_value_t = lashless_process::args::ClockMode::Lockstep)]
        clock: lashless_process::args::ClockMode,
        /// The rate the plant must run at, Hz (default: the configuration's, 1000).
        #[arg(long, value_name = "HZ", allow_negative_numbers = true)]
        rate: Option<lashless::config::RateHz>,
        /// The plant's run length (its --duration), s; at least 1000 ticks.
        #[arg(long, value_name = "S", default_value_t = 3.0, allow_negative_numbers = true)]
        duration: f64,
        /// Test torque τ, N·m (keep it small on real hardware).
        #[arg(long, value_name = "NM", default_value_t = 1.0, allow_negative_numbers = true)]
        torque: f64,
        /// The run configuration the plant was given (its [timing] and [watchdog] are expected).
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// How long to wait for the plant's first sample before failing, s.
        #[arg(long, value_name = "S", default_value_t = 10.0, allow_negative_numbers = true)]
        wait_first: f64,
        /// Print the clauses as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Forward every topic of a running loop to zenoh (keys `lashless/<namespace>/<topic>`, each sample the wire type's bytes with encoding `application/octet-stream;<type name>`), for `echo`, `record` and `monitor --zenoh` on another machine (a monitor: never holds the loop). With neither flag it listens on tcp/127.0.0.1:7447.
    Bridge {
        /// Loop namespace.
        #[arg(long, default_value = "default")]
        namespace: String,
        /// Zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable); a plain one beyond loopback needs --insecure.
        #[arg(long, value_name = "ENDPOINT")]
        listen: Vec<String>,
        /// Zenoh endpoint (a router or the operator's machine) to connect to (repeatable).
        #[arg(long, value_name = "ENDPOINT")]
        connect: Vec<String>,
        /// Listen in plain TCP/UDP/WebSocket on an address other than loopback: anyone who can reach the port reads the loop in clear.
        #[arg(long)]
        insecure: bool,
    },
    /// Draw the standard plot (θr/θl, θd with the ±a band, Tm/Ts, mode) of a trace CSV or an MCAP recording.
    Plot {
        /// Trace CSV (`lashctl sim --out`, launch.sh's trace.csv, `lashctl record --out`; columns are found by header name) or MCAP recording (`.mcap`: its `/trace` channel).
        file: PathBuf,
        /// PNG to write.
        #[arg(long, value_name = "FILE.png")]
        out: PathBuf,
        /// The run's configuration (for the nominal and true half gap a and the title), e.g. launch.sh's run.toml.
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// True half gap of the plant, rad, when it differs from the nominal (drawn as dashed ±a lines).
        #[arg(long, value_name = "RAD", allow_negative_numbers = true)]
        backlash: Option<f64>,
    },
    /// Serve a running loop's topics over the Foxglove WebSocket protocol, for the Foxglove app's live view (a monitor: never holds the loop).
    Foxglove {
        /// Loop namespace.
        #[arg(long, default_value = "default")]
        namespace: String,
        /// Address to listen on.
        #[arg(long, default_value = "127.0.0.1")]
        host: String,
        /// Port to listen on (0: any free one, printed on stderr).
        #[arg(long, default_value_t = 8765)]
        port: u16,
        /// Largest message rate per topic, Hz of loop time (events are never decimated); default every sample.
        #[arg(long, value_name = "HZ", allow_negative_numbers = true)]
        max_rate: Option<f64>,
        /// Also let in WebSocket handshakes from web pages of this origin (e.g. `https://plots.example.org`); repeatable. Clients that send no origin, Foxglove's web app and this machine's pages (localhost) are let in; any other page is refused with 403.
        #[arg(long, value_name = "ORIGIN")]
        allow_origin: Vec<String>,
        #[command(flatten)]
        scenario: ScenarioArgs,
    },
    /// Start the process set of one scenario (recorder, controller instances, reference, supervisor, plant), record every tick, stop it all cleanly at the end or on Ctrl-C (exit 130; SIGTERM 143), and write DIR/trace.csv, metrics.json, events.csv, run.toml and logs/. `scripts/launch.sh` runs this.
    Up(Box<crate::ops::up::UpArgs>),
    /// Print the byte layout of every wire type as Markdown, from the wire types' field tables (offset, field, type, unit, meaning): the page docs/wire-layout.md.
    WireLayout,
    /// Compute the docs/architecture.md §5 metrics of a trace CSV or an MCAP recording.
    Metrics {
        /// Trace CSV or MCAP recording (`.mcap`).
        trace: PathBuf,
        #[command(flatten)]
        scenario: ScenarioArgs,
    },
    /// Print the timeline of a tick's critical path (each hop and each process's work, p50 and p99) from the stamps of a profiled run: `lashctl up --profile`'s DIR/profile, or any folder a run with LASHLESS_PROFILE=DIR wrote.
    Profile {
        /// The folder of stamp tables (plant.csv, supervisor.csv, contact-a.csv, backlash-a.csv).
        dir: PathBuf,
        /// Print JSON (`[{"name", "ticks", "p50_us", "p99_us"}, …]`) instead of a table.
        #[arg(long)]
        json: bool,
    },
}

impl Command {
    /// Whether the command watches the stop flag (Ctrl-C, SIGTERM) and ends itself
    /// cleanly: a loop tool that holds iceoryx2 resources, or a long search that stops
    /// between runs. The others keep the signals' default action, so Ctrl-C ends them at
    /// once (130, 143): they hold nothing to tidy, and a flag they never look at would
    /// only make them deaf to it.
    pub fn watches_stop(&self) -> bool {
        match self {
            Command::Record { .. }
            | Command::Cleanup { .. }
            | Command::Swap { .. }
            | Command::Status { .. }
            | Command::Echo { .. }
            | Command::Monitor { .. }
            | Command::Tune { .. }
            | Command::Identify { .. }
            | Command::CheckDriver { .. }
            | Command::Bridge { .. }
            | Command::Foxglove { .. }
            | Command::Up(_) => true,
            Command::Sim { .. }
            | Command::Figures { .. }
            | Command::Sweep { .. }
            | Command::ReplayPlant { .. }
            | Command::Design { .. }
            | Command::Scenario { .. }
            | Command::Plot { .. }
            | Command::WireLayout
            | Command::Metrics { .. }
            | Command::Profile { .. } => false,
        }
    }
}
