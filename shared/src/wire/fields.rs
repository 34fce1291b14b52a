//! The field table of every wire type, derived from the struct (`#[derive(Fields)]`,
//! crate `lashless-derive`): what `echo` prints, what `record` and the MCAP and Foxglove
//! schemas name, and what `docs/wire-layout.md` documents, all from one declaration.
//!
//! A wire type has two views. Its *layout* is every field as the compiler placed it,
//! padding included (offset, size, type): the byte contract a C or Python peer mirrors.
//! Its *columns* are what a reader sees: padding left out, codes decoded
//! (`mode=accelerate`), per-slot pairs split into one column each
//! (`flank_negative`, `flank_positive`).
//!
//! Text lines are `name=value` pairs separated by spaces; JSON is one object per sample
//! with the same names. Floats use Rust's shortest round-trip form (non-finite floats are
//! `NaN`/`inf` in text and `null` in JSON); flags are printed as their names in text
//! (`flags=fallback|saturated`) and as the raw bit field in JSON.

use std::fmt::Write as _;

pub use lashless_derive::Fields;

use super::{
    FLAG_CREEP, FLAG_END_OF_RUN, FLAG_FALLBACK, FLAG_MISSED, FLAG_PREDICTED, FLAG_SATURATED,
    FLAG_STALLED, FLAG_TRUTH,
};

/// One field value of a sample, as a reader sees it.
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

impl From<u64> for Value {
    fn from(v: u64) -> Self {
        Value::U(v)
    }
}
impl From<u32> for Value {
    fn from(v: u32) -> Self {
        Value::U(v.into())
    }
}
impl From<u8> for Value {
    fn from(v: u8) -> Self {
        Value::U(v.into())
    }
}
impl From<i32> for Value {
    fn from(v: i32) -> Self {
        Value::I(v.into())
    }
}
impl From<i8> for Value {
    fn from(v: i8) -> Self {
        Value::I(v.into())
    }
}
impl From<f64> for Value {
    fn from(v: f64) -> Self {
        Value::F(v)
    }
}

/// A sample's columns with their values, in wire order.
pub type FieldValues = Vec<(&'static str, Value)>;

/// How a column's values are typed (its JSON schema, its CSV form).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// An integer.
    Int,
    /// A float (`null` in JSON when not finite).
    Float,
    /// `FLAG_*` bits: names in text, the integer in JSON.
    Flags,
    /// Zero-padded UTF-8 text.
    Text,
    /// A wire code shown by its name, or the raw number a peer made up.
    Code,
    /// An array of floats.
    FloatList,
}

impl Kind {
    /// The JSON schema of a value of this kind.
    pub fn json_schema(self) -> &'static str {
        match self {
            Kind::Int | Kind::Flags => r#"{"type":"integer"}"#,
            Kind::Float => r#"{"type":["number","null"]}"#,
            Kind::Text => r#"{"type":"string"}"#,
            Kind::Code => r#"{"type":["string","integer"]}"#,
            Kind::FloatList => r#"{"type":"array","items":{"type":["number","null"]}}"#,
        }
    }
}

/// One column of a wire type: a field (or one element of a split pair) as shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Column {
    /// The name in text, JSON, schemas and CSV headers.
    pub name: &'static str,
    /// The unit (`rad`, `N·m`), or empty.
    pub unit: &'static str,
    /// The field's doc comment.
    pub doc: &'static str,
    /// How its values are typed.
    pub kind: Kind,
}

/// One field as the compiler laid it out.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldLayout {
    /// The Rust field name.
    pub name: &'static str,
    /// Byte offset from the start of the sample.
    pub offset: usize,
    /// Size in bytes.
    pub size: usize,
    /// The type as `f64`, `u8[32]`, `f64[2][8]` (outermost dimension first).
    pub ty: String,
    /// The unit, or empty.
    pub unit: &'static str,
    /// The field's doc comment.
    pub doc: &'static str,
}

/// A wire type's field table (derive it with `#[derive(Fields)]`).
pub trait Fields {
    /// How many columns [`Fields::columns`] has.
    const COUNT: usize;

    /// Every field in declaration order, padding included.
    fn layout() -> Vec<FieldLayout>;

    /// The columns a reader sees, in wire order.
    fn columns() -> &'static [Column];

    /// This sample's value of each column, in the order of [`Fields::columns`].
    fn values(&self) -> Vec<Value>;

    /// Column names with this sample's values.
    fn fields(&self) -> FieldValues {
        Self::columns().iter().map(|c| c.name).zip(self.values()).collect()
    }
}

/// A plain field type of the wire: its text in the layout page.
pub trait WireType {
    /// `f64`, `u8[32]`, `f64[2][8]`.
    fn type_text() -> String;
}

macro_rules! scalar {
    ($($t:ty),*) => {$(
        impl WireType for $t {
            fn type_text() -> String {
                stringify!($t).to_string()
            }
        }
    )*};
}
scalar!(u8, i8, u32, i32, u64, f64);

impl<T: WireType, const N: usize> WireType for [T; N] {
    fn type_text() -> String {
        let inner = T::type_text();
        match inner.split_once('[') {
            Some((base, dims)) => format!("{base}[{N}][{dims}"),
            None => format!("{inner}[{N}]"),
        }
    }
}

/// A code of the wire (`ModeCode`, `Slot`, `EventKind`, a law code) named by its value.
pub trait WireCode {
    /// The code's name, `None` for a value no version defines.
    fn code_name(raw: u64) -> Option<&'static str>;
}

/// A code as its name, or the raw number when a peer sent an unknown one.
pub fn code_value<C: WireCode>(raw: u64) -> Value {
    C::code_name(raw).map_or(Value::U(raw), |n| Value::S(n.into()))
}

/// `FLAG_*` bits as names joined by `|` (`0` when none; unknown bits in hex).
pub fn flag_names(flags: u32) -> String {
    const NAMES: [(u32, &str); 8] = [
        (FLAG_END_OF_RUN, "end_of_run"),
        (FLAG_FALLBACK, "fallback"),
        (FLAG_SATURATED, "saturated"),
        (FLAG_TRUTH, "truth"),
        (FLAG_CREEP, "creep"),
        (FLAG_MISSED, "missed"),
        (FLAG_STALLED, "stalled"),
        (FLAG_PREDICTED, "predicted"),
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
pub fn to_text(fields: &[(&'static str, Value)]) -> String {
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

/// `s` as a JSON string literal.
fn json_str(s: &str, out: &mut String) {
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 => {
                let _ = write!(out, "\\u{:04x}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
}

/// One sample as a JSON object on one line (no newline).
pub fn to_json(fields: &[(&'static str, Value)]) -> String {
    let mut out = String::with_capacity(64 * fields.len());
    out.push('{');
    for (i, (k, v)) in fields.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        json_str(k, &mut out);
        out.push(':');
        match v {
            Value::U(x) => {
                let _ = write!(out, "{x}");
            }
            Value::I(x) => {
                let _ = write!(out, "{x}");
            }
            Value::F(x) => json_f64(*x, &mut out),
            Value::S(s) => json_str(s, &mut out),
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

/// The JSON schema (draft 2020-12) of a wire type's JSON objects, titled `title`: every
/// column required, described by its doc comment.
pub fn json_schema<T: Fields>(title: &str) -> String {
    let mut props = String::new();
    let mut required = String::new();
    for (i, c) in T::columns().iter().enumerate() {
        if i > 0 {
            props.push(',');
            required.push(',');
        }
        json_str(c.name, &mut props);
        props.push(':');
        // The kind's schema with the doc comment (which names the unit) as description.
        let schema = c.kind.json_schema();
        props.push_str(&schema[..schema.len() - 1]);
        props.push_str(",\"description\":");
        json_str(c.doc, &mut props);
        props.push('}');
        json_str(c.name, &mut required);
    }
    let mut out =
        String::from("{\"$schema\":\"https://json-schema.org/draft/2020-12/schema\",\"title\":");
    json_str(title, &mut out);
    let _ =
        write!(out, ",\"type\":\"object\",\"properties\":{{{props}}},\"required\":[{required}]}}");
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::config::LawKind;
    use crate::wire::{
        ActuatorSample, ControlSample, CycleSample, EventKind, EventSample, FLAG_FALLBACK,
        FLAG_SATURATED, ReferenceSample, SensorSample, encode_name,
    };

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
        assert_eq!(f.len(), CycleSample::COUNT);
        let v: serde_json::Value = serde_json::from_str(&to_json(&f)).unwrap();
        assert_eq!(v["handover_state_backlash"].as_array().unwrap().len(), 8);
        assert_eq!(v["active_law_contact"], "none-yet");
        let event = EventSample::new(9, EventKind::DeadlineMiss, f64::NAN, "late by 3 ticks");
        let text = to_text(&event.fields());
        assert_eq!(text, "tick=9 value=NaN kind=deadline_miss detail=\"late by 3 ticks\"");
        let v: serde_json::Value = serde_json::from_str(&to_json(&event.fields())).unwrap();
        assert!(v["value"].is_null());
        assert_eq!(v["detail"], "late by 3 ticks");
        fn every_field_is_shown<T: Fields>(sample: &T) {
            let columns = T::columns();
            let v: serde_json::Value = serde_json::from_str(&to_json(&sample.fields())).unwrap();
            assert_eq!(v.as_object().unwrap().len(), columns.len());
            // Every field but padding is a column, or split into `<field>_<part>` columns.
            for field in T::layout() {
                let shown = columns.iter().any(|c| {
                    c.name == field.name
                        || c.name.strip_prefix(field.name).is_some_and(|r| r.starts_with('_'))
                });
                let padding = field.name.starts_with("reserved") || field.name == "horizon_len";
                assert!(shown != padding, "{}: shown {shown}, padding {padding}", field.name);
            }
        }
        every_field_is_shown(&SensorSample::default());
        every_field_is_shown(&ReferenceSample::default());
        every_field_is_shown(&cycle);
        every_field_is_shown(&ControlSample::default());
        every_field_is_shown(&ActuatorSample::default());
        every_field_is_shown(&event);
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
