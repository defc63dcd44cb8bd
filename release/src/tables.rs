//! Parquet tables of a release: one per sparse event stream, one row per event.
//!
//! Every table has `session`, `participant` (pseudonym), `trial` (the trial the event falls
//! in, by the session's trial markers; null before the first), `log_time_ns`, `stamp_ns`,
//! `source` and `seq`, then one column per top-level field of the event: integers, floats,
//! booleans and strings as such, anything else (lists, objects) as JSON text; a field named
//! like one of the first columns is `event_<name>`. Pages are written uncompressed.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use arrow_array::{ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;

use deixis_schemas::EventKind;

use crate::{file_error, ReleaseError};

/// The streams that get a table (`speech/words` → `tables/speech_words.parquet`).
pub const TABLE_STREAMS: [EventKind; 12] = [
    EventKind::SpeechWords,
    EventKind::Gesture,
    EventKind::PointingRay,
    EventKind::SceneObjects,
    EventKind::PlanRequest,
    EventKind::PlanProgram,
    EventKind::LlmExchange,
    EventKind::RobotCommand,
    EventKind::RobotResult,
    EventKind::RobotSay,
    EventKind::StudyTrial,
    EventKind::ParticipantAnswer,
];

/// The columns every table starts with.
const FIXED: [&str; 7] = [
    "session",
    "participant",
    "trial",
    "log_time_ns",
    "stamp_ns",
    "source",
    "seq",
];

struct Row {
    session: String,
    participant: String,
    trial: Option<u64>,
    log_ns: u64,
    event: serde_json::Value,
}

/// Rows gathered while exporting, by stream.
#[derive(Default)]
pub struct Rows {
    by_stream: BTreeMap<String, Vec<Row>>,
}

impl Rows {
    /// Adds an event if its stream has a table.
    pub fn add(
        &mut self,
        stream: &str,
        session: &str,
        participant: &str,
        trial: Option<u64>,
        log_ns: u64,
        payload: &[u8],
    ) {
        if !EventKind::of_stream(stream).is_some_and(|k| TABLE_STREAMS.contains(&k)) {
            return;
        }
        let Ok(event) = serde_json::from_slice(payload) else {
            return;
        };
        self.by_stream
            .entry(stream.to_string())
            .or_default()
            .push(Row {
                session: session.to_string(),
                participant: participant.to_string(),
                trial,
                log_ns,
                event,
            });
    }

    /// Writes every table into `dir`; (file name, rows) of each.
    pub fn write(self, dir: &Path) -> Result<Vec<(String, u64)>, ReleaseError> {
        let mut written = Vec::new();
        for (stream, mut rows) in self.by_stream {
            // By pseudonym, then session and time: the order says nothing of the recorded ids
            // (the sessions were read in P01, P02, ... order).
            rows.sort_by(|a, b| {
                (&a.participant, &a.session, a.log_ns).cmp(&(&b.participant, &b.session, b.log_ns))
            });
            let file = format!("{}.parquet", stream.replace('/', "_"));
            let path = dir.join(&file);
            let batch = batch(&rows).map_err(|e| file_error(&path, e))?;
            let out = std::fs::File::create(&path).map_err(|e| file_error(&path, e))?;
            let props = WriterProperties::builder()
                .set_compression(Compression::UNCOMPRESSED)
                .build();
            let mut writer = ArrowWriter::try_new(out, batch.schema(), Some(props))
                .map_err(|e| file_error(&path, e))?;
            writer.write(&batch).map_err(|e| file_error(&path, e))?;
            writer.close().map_err(|e| file_error(&path, e))?;
            written.push((file, rows.len() as u64));
        }
        Ok(written)
    }
}

/// The type a field's values share.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Column {
    Int,
    Float,
    Bool,
    Text,
    Json,
}

fn column_of(values: impl Iterator<Item = Option<serde_json::Value>>) -> Column {
    let mut column: Option<Column> = None;
    for v in values.flatten() {
        let this = match &v {
            serde_json::Value::Null => continue,
            serde_json::Value::Bool(_) => Column::Bool,
            serde_json::Value::Number(n) if n.as_i64().is_some() => Column::Int,
            serde_json::Value::Number(_) => Column::Float,
            serde_json::Value::String(_) => Column::Text,
            _ => Column::Json,
        };
        column = Some(match (column, this) {
            (None, t) => t,
            (Some(a), b) if a == b => a,
            (Some(Column::Int | Column::Float), Column::Int | Column::Float) => Column::Float,
            _ => Column::Json,
        });
    }
    column.unwrap_or(Column::Text)
}

fn batch(rows: &[Row]) -> Result<RecordBatch, String> {
    let envelope = |r: &Row, key: &str| r.event.get("envelope").and_then(|e| e.get(key)).cloned();
    let mut fields = vec![
        Field::new("session", DataType::Utf8, false),
        Field::new("participant", DataType::Utf8, false),
        Field::new("trial", DataType::Int64, true),
        Field::new("log_time_ns", DataType::Int64, false),
        Field::new("stamp_ns", DataType::Int64, true),
        Field::new("source", DataType::Utf8, true),
        Field::new("seq", DataType::Int64, true),
    ];
    let as_i64 = |v: Option<serde_json::Value>| v.and_then(|v| v.as_i64());
    let mut columns: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from_iter_values(
            rows.iter().map(|r| r.session.as_str()),
        )),
        Arc::new(StringArray::from_iter_values(
            rows.iter().map(|r| r.participant.as_str()),
        )),
        Arc::new(
            (rows
                .iter()
                .map(|r| r.trial.and_then(|t| i64::try_from(t).ok())))
            .collect::<Int64Array>(),
        ),
        Arc::new(Int64Array::from_iter_values(
            rows.iter()
                .map(|r| i64::try_from(r.log_ns).unwrap_or(i64::MAX)),
        )),
        Arc::new((rows.iter().map(|r| as_i64(envelope(r, "stamp_ns")))).collect::<Int64Array>()),
        Arc::new(
            (rows
                .iter()
                .map(|r| envelope(r, "source").and_then(|v| v.as_str().map(str::to_string))))
            .collect::<StringArray>(),
        ),
        Arc::new((rows.iter().map(|r| as_i64(envelope(r, "seq")))).collect::<Int64Array>()),
    ];
    // The event's own fields, in name order, as the first event with each has it.
    let mut names: Vec<String> = Vec::new();
    for r in rows {
        if let Some(map) = r.event.as_object() {
            for k in map.keys() {
                if k != "envelope" && !names.contains(k) {
                    names.push(k.clone());
                }
            }
        }
    }
    names.sort();
    for name in names {
        let value = |r: &Row| r.event.get(&name).cloned();
        let (data_type, array): (DataType, ArrayRef) = match column_of(rows.iter().map(value)) {
            Column::Int => (
                DataType::Int64,
                Arc::new(
                    (rows.iter().map(|r| value(r).and_then(|v| v.as_i64())))
                        .collect::<Int64Array>(),
                ),
            ),
            Column::Float => (
                DataType::Float64,
                Arc::new(
                    (rows.iter().map(|r| value(r).and_then(|v| v.as_f64())))
                        .collect::<Float64Array>(),
                ),
            ),
            Column::Bool => (
                DataType::Boolean,
                Arc::new(
                    (rows.iter().map(|r| value(r).and_then(|v| v.as_bool())))
                        .collect::<BooleanArray>(),
                ),
            ),
            Column::Text => (
                DataType::Utf8,
                Arc::new(
                    (rows
                        .iter()
                        .map(|r| value(r).and_then(|v| v.as_str().map(str::to_string))))
                    .collect::<StringArray>(),
                ),
            ),
            Column::Json => (
                DataType::Utf8,
                Arc::new(
                    (rows
                        .iter()
                        .map(|r| value(r).filter(|v| !v.is_null()).map(|v| v.to_string())))
                    .collect::<StringArray>(),
                ),
            ),
        };
        // An event's own field named like a column above (a trial marker's `trial`, a plan
        // request's) keeps its value as `event_<name>`.
        let column = if FIXED.contains(&name.as_str()) {
            format!("event_{name}")
        } else {
            name.clone()
        };
        fields.push(Field::new(&column, data_type, true));
        columns.push(array);
    }
    RecordBatch::try_new(Arc::new(Schema::new(fields)), columns).map_err(|e| e.to_string())
}
