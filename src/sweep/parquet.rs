//! The results table as Parquet: typed columns (u64 ids and counters, f64 values, UTF-8
//! text), each field's unit in its metadata (`unit`), and the sweep's provenance in the
//! file's metadata (`evsim.fingerprint`, `evsim.total_runs`, `evsim.shard`, `evsim.spec`).
//! Written atomically (see [`super::write_atomically`]).

use std::collections::HashMap;
use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, Int64Type, UInt64Type};
use arrow_array::{ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray, UInt64Array};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;

use super::table::{
    ColumnKind, EVENT_COUNTS, InputColumn, InputValue, OUTPUTS, RunOutputs, RunRow, STATS, Table,
    TableMeta, WALL_TIME,
};
use super::{Shard, SweepError, write_atomically};

/// Rows per record batch (and row group).
const BATCH_ROWS: usize = 65_536;

const META_FINGERPRINT: &str = "evsim.fingerprint";
const META_TOTAL: &str = "evsim.total_runs";
const META_SHARD: &str = "evsim.shard";
const META_SPEC: &str = "evsim.spec";
const META_VERSION: &str = "evsim.version";
/// Field metadata: the unit, and which part of the row a column is.
const UNIT: &str = "unit";
const ROLE: &str = "evsim.role";

fn field(name: &str, data_type: DataType, nullable: bool, role: &str, unit: Option<&str>) -> Field {
    let mut meta = HashMap::from([(ROLE.to_string(), role.to_string())]);
    if let Some(u) = unit {
        meta.insert(UNIT.into(), u.into());
    }
    Field::new(name, data_type, nullable).with_metadata(meta)
}

/// The Arrow schema of a table with these input columns and provenance.
fn schema(inputs: &[InputColumn], meta: &TableMeta) -> Schema {
    let mut fields = vec![field("run", DataType::UInt64, false, "id", None)];
    for c in inputs {
        let t = match c.kind {
            ColumnKind::Float => DataType::Float64,
            ColumnKind::Integer => DataType::Int64,
            ColumnKind::Text => DataType::Utf8,
        };
        fields.push(field(&c.name, t, false, "input", c.unit.as_deref()));
    }
    fields.push(field("status", DataType::Utf8, false, "status", None));
    fields.push(field("error", DataType::Utf8, true, "status", None));
    for (name, unit, _) in OUTPUTS {
        fields.push(field(name, DataType::Float64, true, "output", Some(unit)));
    }
    for (name, _) in EVENT_COUNTS {
        fields.push(field(name, DataType::UInt64, true, "output", None));
    }
    for (name, _) in STATS {
        fields.push(field(name, DataType::UInt64, false, "solver", None));
    }
    fields.push(field(
        WALL_TIME,
        DataType::Float64,
        false,
        "solver",
        Some("s"),
    ));
    Schema::new_with_metadata(fields, file_metadata(meta))
}

fn file_metadata(meta: &TableMeta) -> HashMap<String, String> {
    let mut m = HashMap::from([
        (
            META_FINGERPRINT.to_string(),
            format!("{:016x}", meta.fingerprint),
        ),
        (META_TOTAL.to_string(), meta.total_runs.to_string()),
        (META_SPEC.to_string(), meta.spec.clone()),
        (
            META_VERSION.to_string(),
            env!("CARGO_PKG_VERSION").to_string(),
        ),
    ]);
    if let Some(s) = meta.shard {
        m.insert(META_SHARD.into(), s.to_string());
    }
    m
}

fn batch(
    schema: &Arc<Schema>,
    inputs: &[InputColumn],
    rows: &[RunRow],
) -> Result<RecordBatch, SweepError> {
    let mut columns: Vec<ArrayRef> = Vec::with_capacity(schema.fields().len());
    columns.push(Arc::new(UInt64Array::from_iter_values(
        rows.iter().map(|r| r.run),
    )));
    for (k, c) in inputs.iter().enumerate() {
        let value = |r: &RunRow| r.inputs.get(k).cloned();
        columns.push(match c.kind {
            ColumnKind::Float => {
                Arc::new(Float64Array::from_iter_values(rows.iter().map(
                    |r| match value(r) {
                        Some(InputValue::Float(x)) => x,
                        _ => f64::NAN,
                    },
                )))
            }
            ColumnKind::Integer => {
                Arc::new(Int64Array::from_iter_values(rows.iter().map(
                    |r| match value(r) {
                        Some(InputValue::Integer(i)) => i,
                        _ => 0,
                    },
                )))
            }
            ColumnKind::Text => Arc::new(StringArray::from_iter_values(
                rows.iter()
                    .map(|r| value(r).map(|v| v.to_string()).unwrap_or_default()),
            )),
        });
    }
    columns.push(Arc::new(StringArray::from_iter_values(
        rows.iter().map(RunRow::status),
    )));
    columns.push(Arc::new(StringArray::from_iter(
        rows.iter().map(|r| r.error.as_deref()),
    )));
    for k in 0..OUTPUTS.len() {
        columns.push(Arc::new(Float64Array::from_iter(
            rows.iter().map(|r| r.outputs.as_ref().map(|o| o.values[k])),
        )));
    }
    for k in 0..EVENT_COUNTS.len() {
        columns.push(Arc::new(UInt64Array::from_iter(
            rows.iter().map(|r| r.outputs.as_ref().map(|o| o.events[k])),
        )));
    }
    for k in 0..STATS.len() {
        columns.push(Arc::new(UInt64Array::from_iter_values(
            rows.iter().map(|r| r.stats[k]),
        )));
    }
    columns.push(Arc::new(Float64Array::from_iter_values(
        rows.iter().map(|r| r.wall_time),
    )));
    RecordBatch::try_new(schema.clone(), columns)
        .map_err(|e| SweepError::Table(format!("cannot build the table: {e}")))
}

/// Write the table to `path` as Parquet (Snappy), atomically.
pub fn write_parquet(table: &Table, path: &Path) -> Result<(), SweepError> {
    let schema = Arc::new(schema(&table.inputs, &table.meta));
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_max_row_group_row_count(Some(BATCH_ROWS))
        .build();
    let fail =
        |e: parquet::errors::ParquetError| SweepError::Table(format!("{}: {e}", path.display()));
    write_atomically(path, |file| {
        let mut writer = ArrowWriter::try_new(file, schema.clone(), Some(props)).map_err(fail)?;
        for chunk in table.rows.chunks(BATCH_ROWS) {
            writer
                .write(&batch(&schema, &table.inputs, chunk)?)
                .map_err(fail)?;
        }
        writer.close().map_err(fail)?;
        Ok(())
    })
}

/// Read a table that [`write_parquet`] wrote.
pub fn read_parquet(path: &Path) -> Result<Table, SweepError> {
    let bad = |what: String| SweepError::Table(format!("{}: {what}", path.display()));
    let file = File::open(path).map_err(|e| SweepError::io(path, e))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| bad(e.to_string()))?;
    let schema = builder.schema().clone();
    let md = schema.metadata();
    let get = |k: &str| {
        md.get(k)
            .ok_or_else(|| bad(format!("not an evsim sweep table (no {k})")))
    };
    let meta = TableMeta {
        fingerprint: u64::from_str_radix(get(META_FINGERPRINT)?, 16)
            .map_err(|_| bad(format!("unreadable {META_FINGERPRINT}")))?,
        total_runs: get(META_TOTAL)?
            .parse()
            .map_err(|_| bad(format!("unreadable {META_TOTAL}")))?,
        shard: md
            .get(META_SHARD)
            .map(|s| s.parse::<Shard>())
            .transpose()
            .map_err(|e| bad(e.to_string()))?,
        spec: get(META_SPEC)?.clone(),
    };
    let inputs: Vec<InputColumn> = schema
        .fields()
        .iter()
        .filter(|f| f.metadata().get(ROLE).map(String::as_str) == Some("input"))
        .map(|f| {
            let kind = match f.data_type() {
                DataType::Float64 => Ok(ColumnKind::Float),
                DataType::Int64 => Ok(ColumnKind::Integer),
                DataType::Utf8 => Ok(ColumnKind::Text),
                other => Err(bad(format!("input column {} has type {other}", f.name()))),
            }?;
            Ok(InputColumn {
                name: f.name().clone(),
                kind,
                unit: f.metadata().get(UNIT).cloned(),
            })
        })
        .collect::<Result<_, SweepError>>()?;
    let expected = self::schema(&inputs, &meta);
    let names = |s: &Schema| -> Vec<(String, DataType)> {
        s.fields()
            .iter()
            .map(|f| (f.name().clone(), f.data_type().clone()))
            .collect()
    };
    if names(&expected) != names(&schema) {
        return Err(bad(
            "its columns are not those of an evsim sweep table".into()
        ));
    }

    let reader = builder.build().map_err(|e| bad(e.to_string()))?;
    let mut rows = Vec::new();
    for b in reader {
        let b = b.map_err(|e| bad(e.to_string()))?;
        decode(&b, &inputs, &mut rows).map_err(bad)?;
    }
    Ok(Table { inputs, rows, meta })
}

/// The rows of one batch, whose columns are in [`schema`]'s order.
fn decode(b: &RecordBatch, inputs: &[InputColumn], rows: &mut Vec<RunRow>) -> Result<(), String> {
    let col = |i: usize| b.column(i);
    let u64s = |i: usize| {
        col(i)
            .as_primitive_opt::<UInt64Type>()
            .ok_or("a u64 column is not")
    };
    let f64s = |i: usize| {
        col(i)
            .as_primitive_opt::<Float64Type>()
            .ok_or("an f64 column is not")
    };
    let text = |i: usize| col(i).as_string_opt::<i32>().ok_or("a text column is not");
    let runs = u64s(0)?;
    let n_in = inputs.len();
    let status = text(1 + n_in)?;
    let errors = text(2 + n_in)?;
    let first_out = 3 + n_in;
    let outs: Vec<_> = (0..OUTPUTS.len())
        .map(|k| f64s(first_out + k))
        .collect::<Result<_, _>>()?;
    let first_ev = first_out + OUTPUTS.len();
    let evs: Vec<_> = (0..EVENT_COUNTS.len())
        .map(|k| u64s(first_ev + k))
        .collect::<Result<_, _>>()?;
    let first_st = first_ev + EVENT_COUNTS.len();
    let sts: Vec<_> = (0..STATS.len())
        .map(|k| u64s(first_st + k))
        .collect::<Result<_, _>>()?;
    let wall = f64s(first_st + STATS.len())?;
    use arrow_array::Array;
    for r in 0..b.num_rows() {
        let mut values = Vec::with_capacity(n_in);
        for (k, c) in inputs.iter().enumerate() {
            values.push(match c.kind {
                ColumnKind::Float => InputValue::Float(f64s(1 + k)?.value(r)),
                ColumnKind::Integer => InputValue::Integer(
                    col(1 + k)
                        .as_primitive_opt::<Int64Type>()
                        .ok_or("an i64 column is not")?
                        .value(r),
                ),
                ColumnKind::Text => InputValue::Text(text(1 + k)?.value(r).to_string()),
            });
        }
        let error = match status.value(r) {
            "ok" => None,
            "failed" => Some(if errors.is_null(r) {
                String::new()
            } else {
                errors.value(r).to_string()
            }),
            other => return Err(format!("run {} has status '{other}'", runs.value(r))),
        };
        let outputs = (!outs[0].is_null(r)).then(|| RunOutputs {
            values: std::array::from_fn(|k| outs[k].value(r)),
            events: std::array::from_fn(|k| evs[k].value(r)),
        });
        rows.push(RunRow {
            run: runs.value(r),
            inputs: values,
            error,
            outputs,
            stats: std::array::from_fn(|k| sts[k].value(r)),
            wall_time: wall.value(r),
        });
    }
    Ok(())
}
