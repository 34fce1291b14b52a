//! MCAP recordings (<https://mcap.dev>), the format Foxglove, PlotJuggler and rosbag2
//! open: one channel per loop topic (`/sensor`, `/reference`, `/cycle`,
//! `/control/contact`, `/control/backlash`, `/actuator`, `/events`) and `/trace`, the
//! joined row of every tick that `lashctl plot` and `metrics` read back.
//!
//! Messages are JSON with a JSON schema per channel (`jsonschema` schema encoding, `json`
//! message encoding): self-describing, so Foxglove and PlotJuggler plot any field with
//! no generated code and any language reads them with its JSON parser; the fields and
//! their names are `lashctl echo --json`'s, from the same table ([`crate::echo::Named`]).
//! Protobuf would be smaller but needs a descriptor set and a code generator on the
//! reader's side. Log and publish times are the tick's time t_k = k·Ts in ns, so a
//! recording plots on the loop's own time axis whatever the wall clock did.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use lashless::analysis::trace::{self, HEADER, TraceRow};
use lashless::io::topics::{Topic, TopicId, Visitor};
use lashless::wire::Sample;
use lashless::wire::fields::{Value, json_schema, to_json};

/// The trace channel's topic.
pub const TRACE_TOPIC: &str = "/trace";

/// A recording that cannot be written or read.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    /// The file cannot be created.
    #[error("cannot create {path}: {source}")]
    Create {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The file cannot be written.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: mcap::McapError,
    },
    /// The file cannot be read or is not MCAP.
    #[error("{path}: {message}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
}

/// A channel of a recording: a loop topic, or the joined trace row of each tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// A loop topic's samples.
    Topic(TopicId),
    /// The joined trace row of each tick.
    Trace,
}

impl Channel {
    /// Every channel, in the order they are declared: the topics, then the trace.
    pub fn all() -> impl Iterator<Item = Channel> {
        TopicId::ALL.iter().map(|t| Channel::Topic(*t)).chain([Channel::Trace])
    }

    /// The MCAP topic: `/sensor`, `/control/contact`, …, `/trace`.
    pub fn topic(self) -> String {
        match self {
            Channel::Topic(id) => format!("/{}", id.name()),
            Channel::Trace => TRACE_TOPIC.into(),
        }
    }

    /// Its position in [`Channel::all`].
    fn index(self) -> usize {
        match self {
            Channel::Topic(id) => TopicId::ALL.iter().position(|t| *t == id).unwrap_or(0),
            Channel::Trace => TopicId::ALL.len(),
        }
    }

    /// The schema's name: the wire type's name without its version, or the trace row's.
    pub(crate) fn schema_name(self) -> &'static str {
        match self {
            Channel::Topic(id) => {
                let name = id.sample_name();
                name.rsplit_once('.').map_or(name, |(base, _)| base)
            }
            Channel::Trace => "lashless.TraceRow",
        }
    }

    /// The JSON schema of its messages: the wire type's field table.
    pub(crate) fn schema(self) -> String {
        struct Schema(&'static str);
        impl Visitor for Schema {
            type Output = String;
            fn visit<T: Topic>(&mut self) -> String {
                json_schema::<T::Sample>(self.0)
            }
        }
        match self {
            Channel::Topic(id) => id.accept(&mut Schema(self.schema_name())),
            Channel::Trace => trace_schema(),
        }
    }
}

/// Which trace columns hold text (the instance names); the others are numbers.
fn trace_text_column(name: &str) -> bool {
    matches!(name, "contact_instance" | "backlash_instance")
}

fn trace_schema() -> String {
    let mut props = serde_json::Map::new();
    for name in HEADER.split(',') {
        let t = if trace_text_column(name) { "string" } else { "number" };
        props.insert(name.to_string(), serde_json::json!({"type": [t, "null"]}));
    }
    serde_json::json!({
        "title": Channel::Trace.schema_name(),
        "type": "object",
        "properties": props,
        "required": HEADER.split(',').collect::<Vec<_>>(),
    })
    .to_string()
}

/// A trace row's CSV `line` as one JSON object keyed by the trace CSV's columns (the CSV
/// writer's cells: one format, read back through the one trace reader).
fn trace_json(line: &str) -> String {
    let mut out = String::with_capacity(line.len() * 2);
    out.push('{');
    for (i, (name, cell)) in HEADER.split(',').zip(line.trim_end().split(',')).enumerate() {
        if i > 0 {
            out.push(',');
        }
        out.push('"');
        out.push_str(name);
        out.push_str("\":");
        if trace_text_column(name) {
            out.push_str(&serde_json::Value::from(cell).to_string());
        } else {
            match cell.parse::<f64>() {
                Ok(x) if x.is_finite() => out.push_str(cell),
                _ => out.push_str("null"),
            }
        }
    }
    out.push('}');
    out
}

/// An MCAP recording being written.
pub struct Recording {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channel_ids: Vec<u16>,
    sequence: u32,
    line: String,
}

impl std::fmt::Debug for Recording {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recording").field("path", &self.path).finish_non_exhaustive()
    }
}

impl Recording {
    /// Creates `path` with every channel and its schema declared; `period_s` and the
    /// namespace go into the file's metadata.
    pub fn create(path: &Path, metadata: &[(&str, String)]) -> Result<Recording, McapError> {
        let write_err = |source| McapError::Write { path: path.to_path_buf(), source };
        let file = File::create(path)
            .map_err(|source| McapError::Create { path: path.to_path_buf(), source })?;
        let options = mcap::WriteOptions::new()
            .compression(None)
            .profile("")
            .library(concat!("lashless ", env!("CARGO_PKG_VERSION")));
        let mut writer = options.create(BufWriter::new(file)).map_err(write_err)?;
        let mut channel_ids = Vec::new();
        for ch in Channel::all() {
            let schema = writer
                .add_schema(ch.schema_name(), "jsonschema", ch.schema().as_bytes())
                .map_err(write_err)?;
            let mut meta = BTreeMap::new();
            if ch == Channel::Trace {
                meta.insert("columns".to_string(), HEADER.to_string());
            }
            channel_ids
                .push(writer.add_channel(schema, &ch.topic(), "json", &meta).map_err(write_err)?);
        }
        let meta: BTreeMap<String, String> =
            metadata.iter().map(|(k, v)| ((*k).to_string(), v.clone())).collect();
        writer
            .write_metadata(&mcap::records::Metadata { name: "lashless".into(), metadata: meta })
            .map_err(write_err)?;
        Ok(Recording {
            path: path.to_path_buf(),
            writer,
            channel_ids,
            sequence: 0,
            line: String::with_capacity(256),
        })
    }

    fn write_json(&mut self, channel: Channel, t_s: f64, json: &str) -> Result<(), McapError> {
        let id = self.channel_ids[channel.index()];
        let ns = if t_s.is_finite() && t_s > 0.0 { (t_s * 1e9).round() as u64 } else { 0 };
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: self.sequence,
            log_time: ns,
            publish_time: ns,
        };
        self.writer
            .write_to_known_channel(&header, json.as_bytes())
            .map_err(|source| McapError::Write { path: self.path.clone(), source })
    }

    /// Writes a sample of topic `id` at time `t_s` (its tick's time).
    pub fn write_sample<S: Sample>(
        &mut self,
        id: TopicId,
        t_s: f64,
        sample: &S,
    ) -> Result<(), McapError> {
        debug_assert_eq!(S::wire_name(), id.sample_name(), "a sample on another topic's channel");
        self.write_fields(id, t_s, &sample.fields())
    }

    /// Writes a sample of topic `id`, given as its named fields, at time `t_s`.
    pub fn write_fields(
        &mut self,
        id: TopicId,
        t_s: f64,
        fields: &[(&'static str, Value)],
    ) -> Result<(), McapError> {
        self.write_json(Channel::Topic(id), t_s, &to_json(fields))
    }

    /// Writes the joined trace row of a tick.
    pub fn write_row(&mut self, row: &TraceRow) -> Result<(), McapError> {
        let mut line = std::mem::take(&mut self.line);
        line.clear();
        row.write_csv(&mut line);
        let result = self.write_trace_line(row.t, &line);
        self.line = line;
        result
    }

    /// Writes a tick's trace row already formatted as its CSV `line` (the recorder has
    /// it for the CSV trace), at the tick's time `t_s`.
    pub fn write_trace_line(&mut self, t_s: f64, line: &str) -> Result<(), McapError> {
        self.write_json(Channel::Trace, t_s, &trace_json(line))
    }

    /// Writes the summary and index and closes the file.
    pub fn finish(mut self) -> Result<(), McapError> {
        let path = self.path.clone();
        self.writer.finish().map_err(|source| McapError::Write { path, source })?;
        Ok(())
    }
}

/// Whether `path` names an MCAP file (by its extension).
pub fn is_mcap(path: &Path) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

/// The trace rows of an MCAP recording (its `/trace` channel), through the trace CSV
/// reader.
pub fn read_trace(path: &Path) -> Result<Vec<TraceRow>, RecordingReadError> {
    let file = path.display().to_string();
    let read_err = |message: String| McapError::Read { path: path.to_path_buf(), message };
    let bytes = std::fs::read(path).map_err(|e| read_err(e.to_string()))?;
    let mut csv = String::with_capacity(bytes.len() / 2);
    csv.push_str(HEADER);
    csv.push('\n');
    let columns: Vec<&str> = HEADER.split(',').collect();
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| read_err(e.to_string()))?;
    for message in stream {
        let message = message.map_err(|e| read_err(e.to_string()))?;
        if message.channel.topic != TRACE_TOPIC {
            continue;
        }
        let value: serde_json::Value = serde_json::from_slice(&message.data)
            .map_err(|e| read_err(format!("{TRACE_TOPIC} message {}: {e}", message.sequence)))?;
        for (i, name) in columns.iter().enumerate() {
            if i > 0 {
                csv.push(',');
            }
            match &value[*name] {
                // No truth (a hardware run, or a recording from before the truth columns):
                // the CSV's empty cells.
                serde_json::Value::Null if name.starts_with("truth_") => {}
                serde_json::Value::Null => csv.push_str("NaN"),
                serde_json::Value::String(s) => csv.push_str(s),
                v => csv.push_str(&v.to_string()),
            }
        }
        csv.push('\n');
    }
    Ok(trace::parse_csv(&csv, &file)?)
}

/// A recording that cannot be read back as a trace.
#[derive(Debug, thiserror::Error)]
pub enum RecordingReadError {
    /// Not readable MCAP.
    #[error(transparent)]
    Mcap(#[from] McapError),
    /// Its trace rows are not a trace.
    #[error(transparent)]
    Trace(#[from] trace::TraceError),
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use lashless::analysis::sim::simulate;
    use lashless::config::scenario;

    #[test]
    fn a_simulated_trace_written_as_mcap_reads_back_row_for_row() {
        let mut cfg = scenario("nominal").unwrap();
        cfg.timing.duration_s = 0.5;
        let out = simulate(&cfg).unwrap();
        let dir = std::env::temp_dir().join(format!("lashless-mcap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.mcap");
        let mut rec = Recording::create(&path, &[("period_s", "0.001".into())]).unwrap();
        for row in &out.rows {
            rec.write_row(row).unwrap();
        }
        rec.finish().unwrap();
        let back = read_trace(&path).unwrap();
        assert_eq!(back.len(), out.rows.len());
        for (a, b) in back.iter().zip(&out.rows) {
            // NaN cells (no estimate yet) compare unequal: compare the CSV lines.
            let (mut la, mut lb) = (String::new(), String::new());
            a.write_csv(&mut la);
            b.write_csv(&mut lb);
            assert_eq!(la, lb);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn every_channel_schema_is_json_naming_every_field() {
        for (i, ch) in Channel::all().enumerate() {
            assert_eq!(ch.index(), i, "the channel ids are looked up by position");
        }
        for ch in Channel::all() {
            let schema: serde_json::Value = serde_json::from_str(&ch.schema()).unwrap();
            assert_eq!(schema["type"], "object", "{ch:?}");
            let props = schema["properties"].as_object().unwrap();
            let required = schema["required"].as_array().unwrap();
            assert_eq!(props.len(), required.len(), "{ch:?}");
            assert!(props.len() >= 3, "{ch:?}: {props:?}");
        }
    }
}
