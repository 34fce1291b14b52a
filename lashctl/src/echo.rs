//! `lashctl echo TOPIC`: prints every sample of one loop topic, one line each, every
//! field named — the `ros2 topic echo` of a Lashless loop.
//!
//! The wire types stay free of serialisation derives (they are protocol, owned by
//! `shared`); this module names their fields itself, in wire order, so the printed
//! field order is the documented layout. Padding fields (`reserved`) are left out.
//!
//! Text lines are `name=value` pairs separated by spaces; `--json` prints one JSON object
//! per line (JSON Lines) with the same names. Floats use Rust's shortest round-trip form
//! (non-finite floats are `NaN`/`inf` in text and `null` in JSON); codes are decoded
//! (`mode=accelerate`, `slot=contact`, `kind=deadline_miss`), flags are printed as their
//! names in text (`flags=fallback|saturated`) and as the raw bit field in JSON.

use std::fmt::Write as _;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use lashless::io::ipc::RECORDER_BUFFER;
use lashless::io::topics;
use lashless::wire::{
    ActuatorSample, ControlSample, CycleSample, EventKind, EventSample, FLAG_CREEP,
    FLAG_END_OF_RUN, FLAG_FALLBACK, FLAG_MISSED, FLAG_SATURATED, FLAG_STALLED, FLAG_TRUTH,
    ModeCode, ReferenceSample, SensorSample, Slot, Wire, decode_name,
};
use lashless_process::runtime::{RunError, stopped};

use crate::remote::Source;

/// One field value of a sample.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// An unsigned integer.
    U(u64),
    /// A signed integer.
    I(i64),
    /// A float.
    F(f64),
    /// Text (a decoded name or code).
    S(String),
    /// `FLAG_*` bits.
    Flags(u32),
    /// A fixed array of floats.
    List(Vec<f64>),
}

/// A sample as named fields, in wire order.
pub type Fields = Vec<(&'static str, Value)>;

/// Names the fields of a wire type.
pub trait Named {
    /// The fields of `self`, in wire order, padding left out.
    fn fields(&self) -> Fields;
}

fn name(field: &[u8]) -> Value {
    Value::S(decode_name(field).to_string())
}

/// A mode code as its name, or the raw number when a peer sent an unknown one.
fn mode(code: u8) -> Value {
    ModeCode::from_u8(code).map_or(Value::U(code.into()), |m| Value::S(m.name().into()))
}

/// The name of a mode code, `?` for one a peer made up (for the monitor too).
pub fn mode_name(code: u8) -> &'static str {
    ModeCode::from_u8(code).map_or("?", ModeCode::name)
}

fn law(code: u8) -> Value {
    match code {
        0 => Value::S("none-yet".into()),
        c => match crate::command::law_name(c) {
            "?" => Value::U(c.into()),
            n => Value::S(n.into()),
        },
    }
}

fn slot(code: u8) -> Value {
    match Slot::ALL.iter().find(|s| **s as u8 == code) {
        Some(s) => Value::S(s.name().into()),
        None => Value::U(code.into()),
    }
}

impl Named for SensorSample {
    fn fields(&self) -> Fields {
        vec![
            ("tick", Value::U(self.tick)),
            ("t", Value::F(self.t)),
            ("theta_m", Value::F(self.theta_m)),
            ("theta_l", Value::F(self.theta_l)),
            ("truth_omega_m", Value::F(self.truth_omega_m)),
            ("truth_omega_l", Value::F(self.truth_omega_l)),
            ("truth_shaft_torque", Value::F(self.truth_shaft_torque)),
            ("applied_torque", Value::F(self.applied_torque)),
            ("deadline_misses", Value::U(self.deadline_misses)),
            ("truth_contact", Value::I(self.truth_contact.into())),
            ("flags", Value::Flags(self.flags)),
        ]
    }
}

impl Named for ReferenceSample {
    fn fields(&self) -> Fields {
        vec![
            ("tick", Value::U(self.tick)),
            ("t", Value::F(self.t)),
            ("theta", Value::F(self.theta)),
            ("d_theta", Value::F(self.d_theta)),
            ("dd_theta", Value::F(self.dd_theta)),
            ("flags", Value::Flags(self.flags)),
        ]
    }
}

impl Named for CycleSample {
    fn fields(&self) -> Fields {
        vec![
            ("tick", Value::U(self.tick)),
            ("t", Value::F(self.t)),
            ("theta_r", Value::F(self.theta_r)),
            ("delta_theta_r", Value::F(self.delta_theta_r)),
            ("d_theta_r", Value::F(self.d_theta_r)),
            ("dd_theta_r", Value::F(self.dd_theta_r)),
            ("theta_m", Value::F(self.theta_m)),
            ("theta_l", Value::F(self.theta_l)),
            ("omega_m_hat", Value::F(self.omega_m_hat)),
            ("omega_l_hat", Value::F(self.omega_l_hat)),
            ("error", Value::F(self.error)),
            ("theta_d", Value::F(self.theta_d)),
            ("a_nominal", Value::F(self.a_nominal)),
            ("a_estimate", Value::F(self.a_estimate)),
            ("a_sigma", Value::F(self.a_sigma)),
            ("flank_negative", Value::F(self.flank[0])),
            ("flank_positive", Value::F(self.flank[1])),
            ("flank_sigma_negative", Value::F(self.flank_sigma[0])),
            ("flank_sigma_positive", Value::F(self.flank_sigma[1])),
            ("entry_theta_m", Value::F(self.entry_theta_m)),
            ("entry_theta_m_prev", Value::F(self.entry_theta_m_prev)),
            ("entry_gap", Value::F(self.entry_gap)),
            ("applied_prev", Value::F(self.applied_prev)),
            ("handover_u_contact", Value::F(self.handover_u[0])),
            ("handover_u_backlash", Value::F(self.handover_u[1])),
            ("handover_state_contact", Value::List(self.handover_state[0].to_vec())),
            ("handover_state_backlash", Value::List(self.handover_state[1].to_vec())),
            ("active_contact", name(&self.active[0])),
            ("active_backlash", name(&self.active[1])),
            ("mode", mode(self.mode)),
            ("direction", Value::I(self.direction.into())),
            ("active_law_contact", law(self.active_law[0])),
            ("active_law_backlash", law(self.active_law[1])),
            ("flags", Value::Flags(self.flags)),
        ]
    }
}

impl Named for ControlSample {
    fn fields(&self) -> Fields {
        vec![
            ("tick", Value::U(self.tick)),
            ("u", Value::F(self.u)),
            ("contact_gain", Value::F(self.contact_gain)),
            ("state", Value::List(self.state.to_vec())),
            ("instance", name(&self.instance)),
            ("slot", slot(self.slot)),
            ("law", law(self.law)),
            ("flags", Value::Flags(self.flags)),
        ]
    }
}

impl Named for ActuatorSample {
    fn fields(&self) -> Fields {
        vec![
            ("tick", Value::U(self.tick)),
            ("torque", Value::F(self.torque)),
            ("contact_instance", name(&self.contact_instance)),
            ("backlash_instance", name(&self.backlash_instance)),
            ("mode", mode(self.mode)),
            ("direction", Value::I(self.direction.into())),
            ("flags", Value::Flags(self.flags)),
            // The planned entries only: the rest of the fixed array is unused.
            ("horizon", Value::List(self.plan().to_vec())),
        ]
    }
}

impl Named for EventSample {
    fn fields(&self) -> Fields {
        let kind = match EventKind::from_u32(self.kind) {
            Some(k) => Value::S(k.name().into()),
            None => Value::U(self.kind.into()),
        };
        vec![
            ("tick", Value::U(self.tick)),
            ("value", Value::F(self.value)),
            ("kind", kind),
            ("detail", name(&self.detail)),
        ]
    }
}

/// `FLAG_*` bits as names joined by `|` (`0` when none; unknown bits in hex).
pub fn flag_names(flags: u32) -> String {
    const NAMES: [(u32, &str); 7] = [
        (FLAG_END_OF_RUN, "end_of_run"),
        (FLAG_FALLBACK, "fallback"),
        (FLAG_SATURATED, "saturated"),
        (FLAG_TRUTH, "truth"),
        (FLAG_CREEP, "creep"),
        (FLAG_MISSED, "missed"),
        (FLAG_STALLED, "stalled"),
    ];
    if flags == 0 {
        return "0".into();
    }
    let mut parts: Vec<String> =
        NAMES.iter().filter(|(bit, _)| flags & bit != 0).map(|(_, n)| (*n).to_string()).collect();
    let unknown = NAMES.iter().fold(flags, |f, (bit, _)| f & !bit);
    if unknown != 0 {
        parts.push(format!("{unknown:#x}"));
    }
    parts.join("|")
}

/// Text with spaces or `=` in it is quoted (Rust debug form), so a line splits cleanly
/// on spaces into `name=value` pairs.
fn text_str(s: &str, out: &mut String) {
    if s.is_empty() || s.contains([' ', '=', '"', '\\']) || s.chars().any(char::is_control) {
        let _ = write!(out, "{s:?}");
    } else {
        out.push_str(s);
    }
}

/// One sample as a text line: `name=value` pairs separated by spaces (no newline).
pub fn to_text(fields: &Fields) -> String {
    let mut out = String::with_capacity(64 * fields.len());
    for (i, (k, v)) in fields.iter().enumerate() {
        if i > 0 {
            out.push(' ');
        }
        out.push_str(k);
        out.push('=');
        match v {
            Value::U(x) => {
                let _ = write!(out, "{x}");
            }
            Value::I(x) => {
                let _ = write!(out, "{x}");
            }
            Value::F(x) => {
                let _ = write!(out, "{x}");
            }
            Value::S(s) => text_str(s, &mut out),
            Value::Flags(f) => out.push_str(&flag_names(*f)),
            Value::List(xs) => {
                out.push('[');
                for (j, x) in xs.iter().enumerate() {
                    if j > 0 {
                        out.push(',');
                    }
                    let _ = write!(out, "{x}");
                }
                out.push(']');
            }
        }
    }
    out
}

fn json_f64(x: f64, out: &mut String) {
    if x.is_finite() {
        // Rust's `{:?}` of a finite f64 is valid JSON (shortest round trip, `1.0`, `1e-7`).
        let _ = write!(out, "{x:?}");
    } else {
        out.push_str("null");
    }
}

/// One sample as a JSON object on one line (no newline).
pub fn to_json(fields: &Fields) -> String {
    let mut out = String::with_capacity(64 * fields.len());
    out.push('{');
    for (i, (k, v)) in fields.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        let _ = write!(out, "\"{k}\":");
        match v {
            Value::U(x) => {
                let _ = write!(out, "{x}");
            }
            Value::I(x) => {
                let _ = write!(out, "{x}");
            }
            Value::F(x) => json_f64(*x, &mut out),
            Value::S(s) => {
                out.push_str(&serde_json::Value::String(s.clone()).to_string());
            }
            Value::Flags(f) => {
                let _ = write!(out, "{f}");
            }
            Value::List(xs) => {
                out.push('[');
                for (j, x) in xs.iter().enumerate() {
                    if j > 0 {
                        out.push(',');
                    }
                    json_f64(*x, &mut out);
                }
                out.push(']');
            }
        }
    }
    out.push('}');
    out
}

/// What to echo.
#[derive(Debug, Clone)]
pub struct EchoOptions {
    /// Loop namespace.
    pub namespace: String,
    /// Topic name, one of [`topics::ALL`].
    pub topic: String,
    /// Stop after this many samples (None: until Ctrl-C).
    pub count: Option<u64>,
    /// JSON Lines instead of `name=value` text.
    pub json: bool,
    /// Read from a bridge at this zenoh endpoint instead of shared memory.
    pub zenoh: Option<String>,
}

/// Echoes samples until `--count` is reached or `stop`; then removes the iceoryx2 node
/// counter if nothing else of the namespace runs, so an echo that waited for a loop that
/// never came leaves no file behind.
pub fn run(opts: &EchoOptions, stop: &AtomicBool) -> Result<(), RunError> {
    topics::validate_namespace(&opts.namespace).map_err(RunError::BadInput)?;
    if !topics::ALL.contains(&opts.topic.as_str()) {
        return Err(RunError::BadInput(format!(
            "topic {:?} is unknown: use one of {}",
            opts.topic,
            topics::ALL.join(", ")
        )));
    }
    if opts.count == Some(0) {
        return Err(RunError::BadInput("--count 0 is invalid: use 1 or more samples".into()));
    }
    let source = Source::open(&opts.namespace, "lashctl-echo", opts.zenoh.as_deref())?;
    let result = match opts.topic.as_str() {
        topics::SENSOR => echo::<SensorSample>(&source, opts, stop),
        topics::REFERENCE => echo::<ReferenceSample>(&source, opts, stop),
        topics::CYCLE => echo::<CycleSample>(&source, opts, stop),
        topics::ACTUATOR => echo::<ActuatorSample>(&source, opts, stop),
        topics::EVENTS => echo::<EventSample>(&source, opts, stop),
        // The two control topics, the only others in `topics::ALL`.
        _ => echo::<ControlSample>(&source, opts, stop),
    };
    source.close()?;
    result
}

/// How long an echo over zenoh waits for its first sample before it says so.
const QUIET: Duration = Duration::from_secs(2);

fn echo<T: Named + Wire + Copy + 'static>(
    source: &Source,
    opts: &EchoOptions,
    stop: &AtomicBool,
) -> Result<(), RunError> {
    // A deep queue rides out a slow terminal; when it overflows anyway the oldest samples
    // are dropped (safe overflow): the loop is never held up by an echo.
    // Polled every POLL (no listener: the loop's publishers wake nobody for an echo).
    let rx = source.feed::<T>(&opts.topic, RECORDER_BUFFER)?;
    let service = topics::service_name(&opts.namespace, &opts.topic);
    if let Source::Shm(ep) = source
        && ep.topic::<T>(&opts.topic)?.publishers() == 0
    {
        eprintln!("lashctl echo: nothing publishes {service} yet; waiting (Ctrl-C to stop)");
    }
    let started = std::time::Instant::now();
    let mut told = !source.is_remote();
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut seen = 0u64;
    loop {
        if !told && seen == 0 && started.elapsed() >= QUIET {
            told = true;
            eprintln!(
                "lashctl echo: no sample on zenoh key {service} from {} yet; waiting (Ctrl-C to stop)",
                opts.zenoh.as_deref().unwrap_or("?")
            );
        }
        let mut wrote = false;
        while let Some(sample) = rx.try_recv()? {
            let fields = sample.fields();
            let line = if opts.json { to_json(&fields) } else { to_text(&fields) };
            if !write_line(&mut out, &line)? {
                return Ok(());
            }
            wrote = true;
            seen += 1;
            if opts.count.is_some_and(|n| seen >= n) {
                break;
            }
        }
        if wrote && !flush(&mut out)? {
            return Ok(());
        }
        if opts.count.is_some_and(|n| seen >= n) || stopped(stop) {
            return Ok(());
        }
        std::thread::sleep(POLL);
    }
}

/// How often an echo reads its queue: 100 times a second, 10 samples a read at 1 kHz
/// against a 2048-deep queue.
const POLL: Duration = Duration::from_millis(10);

/// Writes one line; `Ok(false)` when the reader went away (`lashctl echo … | head`),
/// which ends the echo successfully.
fn write_line(out: &mut impl std::io::Write, line: &str) -> Result<bool, RunError> {
    match writeln!(out, "{line}") {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(false),
        Err(e) => Err(RunError::Runtime(format!("cannot write to stdout: {e}"))),
    }
}

fn flush(out: &mut impl std::io::Write) -> Result<bool, RunError> {
    match out.flush() {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(false),
        Err(e) => Err(RunError::Runtime(format!("cannot write to stdout: {e}"))),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use lashless::config::LawKind;
    use lashless::wire::encode_name;

    #[test]
    fn an_actuator_sample_prints_every_field_named_with_codes_decoded() {
        let a = ActuatorSample {
            tick: 42,
            torque: -1.5,
            contact_instance: encode_name("contact-a"),
            backlash_instance: encode_name("backlash-b"),
            mode: 2,
            direction: -1,
            flags: FLAG_FALLBACK | FLAG_SATURATED,
            horizon_len: 2,
            ..ActuatorSample::default()
        };
        let mut a = a;
        a.horizon[..3].copy_from_slice(&[-80.0, 0.5, 7.0]);
        assert_eq!(
            to_text(&a.fields()),
            "tick=42 torque=-1.5 contact_instance=contact-a backlash_instance=backlash-b \
             mode=decelerate direction=-1 flags=fallback|saturated horizon=[-80,0.5]"
        );
        let v: serde_json::Value = serde_json::from_str(&to_json(&a.fields())).unwrap();
        assert_eq!(v["tick"], 42);
        assert_eq!(v["torque"], -1.5);
        assert_eq!(v["mode"], "decelerate");
        assert_eq!(v["flags"], 6);
        assert_eq!(v["backlash_instance"], "backlash-b");
    }

    #[test]
    fn every_wire_type_names_all_its_non_padding_fields_and_json_parses() {
        let cycle =
            CycleSample { tick: 7, handover_state: [[1.0; 8], [2.0; 8]], ..Default::default() };
        let f = cycle.fields();
        // 28 wire fields; the four per-slot pairs are split into one name per slot and
        // the two per-flank pairs into one name per flank.
        assert_eq!(f.len(), 34);
        let v: serde_json::Value = serde_json::from_str(&to_json(&f)).unwrap();
        assert_eq!(v["handover_state_backlash"].as_array().unwrap().len(), 8);
        assert_eq!(v["active_law_contact"], "none-yet");
        let event = EventSample::new(9, EventKind::DeadlineMiss, f64::NAN, "late by 3 ticks");
        let text = to_text(&event.fields());
        assert_eq!(text, "tick=9 value=NaN kind=deadline_miss detail=\"late by 3 ticks\"");
        let v: serde_json::Value = serde_json::from_str(&to_json(&event.fields())).unwrap();
        assert!(v["value"].is_null());
        assert_eq!(v["detail"], "late by 3 ticks");
        for (fields, n) in [
            (SensorSample::default().fields(), 11),
            (ReferenceSample::default().fields(), 6),
            (ControlSample::default().fields(), 8),
        ] {
            assert_eq!(fields.len(), n);
            let v: serde_json::Value = serde_json::from_str(&to_json(&fields)).unwrap();
            assert_eq!(v.as_object().unwrap().len(), n);
        }
    }

    #[test]
    fn a_gap_estimate_event_and_the_adaptive_law_print_by_name() {
        let e = EventSample::new(3100, EventKind::GapEstimate, 0.08, "settled at 0.08000 rad");
        assert_eq!(
            to_text(&e.fields()),
            "tick=3100 value=0.08 kind=gap_estimate detail=\"settled at 0.08000 rad\""
        );
        let c = ControlSample { law: LawKind::Adaptive.code(), ..Default::default() };
        let v: serde_json::Value = serde_json::from_str(&to_json(&c.fields())).unwrap();
        assert_eq!(v["law"], "adaptive");
    }

    #[test]
    fn unknown_codes_from_a_peer_print_as_numbers_not_panics() {
        let a = ActuatorSample { mode: 9, flags: 1 << 20, ..Default::default() };
        let text = to_text(&a.fields());
        assert!(text.contains("mode=9") && text.contains("flags=0x100000"), "{text}");
        let e = EventSample { kind: 99, ..EventSample::new(0, EventKind::Swap, 0.0, "") };
        assert!(to_text(&e.fields()).contains("kind=99 detail=\"\""));
    }
}
