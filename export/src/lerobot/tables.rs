//! LeRobot's parquet tables: the frames (`data/chunk-XXX/file-XXX.parquet`, one row group per episode, snappy),
//! the tasks (`meta/tasks.parquet`, with the pandas metadata that makes `task` its index) and the episodes
//! (`meta/episodes/chunk-000/file-000.parquet`). Vectors are `fixed_size_list<float32>[D]`.

use std::collections::HashMap;
use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use arrow_array::builder::{ListBuilder, StringBuilder};
use arrow_array::{
    Array, ArrayRef, FixedSizeListArray, Float32Array, Float64Array, Int64Array, RecordBatch, StringArray,
};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

/// Why a table could not be written.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// Arrow refused the columns.
    #[error("arrow: {0}")]
    Arrow(#[from] arrow_schema::ArrowError),
    /// Parquet refused them.
    #[error("parquet: {0}")]
    Parquet(#[from] parquet::errors::ParquetError),
    /// The file could not be made.
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

fn item() -> Arc<Field> {
    Arc::new(Field::new("item", DataType::Float32, true))
}

fn properties() -> WriterProperties {
    WriterProperties::builder().set_compression(Compression::SNAPPY).build()
}

/// The frame table's columns: each vector feature's name and width, then the five LeRobot defaults.
pub fn data_schema(vectors: &[(String, usize)]) -> SchemaRef {
    let mut fields: Vec<Field> = vectors
        .iter()
        .map(|(name, width)| Field::new(name, DataType::FixedSizeList(item(), *width as i32), false))
        .collect();
    fields.push(Field::new("timestamp", DataType::Float32, false));
    for name in ["frame_index", "episode_index", "index", "task_index"] {
        fields.push(Field::new(name, DataType::Int64, false));
    }
    Arc::new(Schema::new(fields))
}

/// One episode's rows for the frame table.
pub struct EpisodeFrames<'a> {
    /// Per vector feature (in the schema's order), one row per frame.
    pub vectors: Vec<&'a [Vec<f64>]>,
    /// The episode's number in the export.
    pub episode_index: i64,
    /// The global index of its first row.
    pub first_index: i64,
    /// Its task's number.
    pub task_index: i64,
    /// Frames a second.
    pub fps: f64,
}

/// A frame table being written.
pub struct DataFile {
    writer: ArrowWriter<File>,
    schema: SchemaRef,
}

impl DataFile {
    /// Creates the file at `path` with `schema`.
    pub fn create(path: &Path, schema: SchemaRef) -> Result<Self, TableError> {
        let file = File::options().write(true).create_new(true).open(path)?;
        let writer = ArrowWriter::try_new(file, schema.clone(), Some(properties()))?;
        Ok(Self { writer, schema })
    }

    /// Appends an episode as one row group.
    pub fn append(&mut self, ep: &EpisodeFrames<'_>) -> Result<(), TableError> {
        let rows = ep.vectors.first().map_or(0, |v| v.len());
        let mut columns: Vec<ArrayRef> = Vec::new();
        for (k, values) in ep.vectors.iter().enumerate() {
            let DataType::FixedSizeList(_, width) = self.schema.field(k).data_type() else {
                unreachable!("the schema's vector columns come first")
            };
            let flat: Float32Array = values.iter().flat_map(|row| row.iter().map(|&v| v as f32)).collect();
            columns.push(Arc::new(FixedSizeListArray::try_new(item(), *width, Arc::new(flat), None)?));
        }
        // LeRobot's timestamps are frame index over fps by definition; the recorded times made the grid.
        columns.push(Arc::new((0..rows).map(|i| (i as f64 / ep.fps) as f32).collect::<Float32Array>()));
        columns.push(Arc::new((0..rows as i64).collect::<Int64Array>()));
        columns.push(Arc::new(std::iter::repeat_n(ep.episode_index, rows).collect::<Int64Array>()));
        columns.push(Arc::new((ep.first_index..ep.first_index + rows as i64).collect::<Int64Array>()));
        columns.push(Arc::new(std::iter::repeat_n(ep.task_index, rows).collect::<Int64Array>()));
        let batch = RecordBatch::try_new(self.schema.clone(), columns)?;
        self.writer.write(&batch)?;
        self.writer.flush()?;
        Ok(())
    }

    /// Bytes written so far.
    pub fn bytes(&self) -> usize {
        self.writer.bytes_written()
    }

    /// Writes the footer and flushes the file to disk.
    pub fn close(self) -> Result<(), TableError> {
        let file = self.writer.into_inner()?;
        file.sync_all()?;
        Ok(())
    }
}

fn write_table(path: &Path, batch: &RecordBatch, pandas: Option<String>) -> Result<(), TableError> {
    let file = File::options().write(true).create_new(true).open(path)?;
    let mut writer = ArrowWriter::try_new(file, batch.schema(), Some(properties()))?;
    if let Some(p) = pandas {
        writer.append_key_value_metadata(KeyValue::new("pandas".to_owned(), p));
    }
    writer.write(batch)?;
    writer.into_inner()?.sync_all()?;
    Ok(())
}

/// The pandas metadata of a frame with `task_index` as its column and `task` (text) as its index, as
/// `DataFrame.to_parquet` writes it: LeRobot reads the task's text as the index's value.
fn tasks_pandas_metadata() -> String {
    serde_json::json!({
        "index_columns": ["task"],
        "column_indexes": [{
            "name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object",
            "metadata": {"encoding": "UTF-8"},
        }],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
             "metadata": null},
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object",
             "metadata": null},
        ],
        "creator": {"library": "dexmouse", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.3",
    })
    .to_string()
}

/// Writes `meta/tasks.parquet`: task `k` is `tasks[k]`.
pub fn write_tasks(path: &Path, tasks: &[String]) -> Result<(), TableError> {
    let pandas = tasks_pandas_metadata();
    let schema = Schema::new_with_metadata(
        vec![Field::new("task_index", DataType::Int64, false), Field::new("task", DataType::Utf8, false)],
        HashMap::from([("pandas".to_owned(), pandas.clone())]),
    );
    let batch = RecordBatch::try_new(
        Arc::new(schema),
        vec![
            Arc::new((0..tasks.len() as i64).collect::<Int64Array>()),
            Arc::new(tasks.iter().map(Some).collect::<StringArray>()),
        ],
    )?;
    write_table(path, &batch, Some(pandas))
}

/// Where one camera's frames of an episode are.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoSpan {
    /// The mp4's chunk.
    pub chunk_index: i64,
    /// The mp4's file.
    pub file_index: i64,
    /// The episode's first frame's time within the mp4, s.
    pub from_timestamp: f64,
    /// The time just after its last frame, s.
    pub to_timestamp: f64,
}

/// One row of `meta/episodes`.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRow {
    /// 0.. in the export.
    pub episode_index: i64,
    /// Its task's text.
    pub task: String,
    /// Frames.
    pub length: i64,
    /// Where its frames are: the data file's chunk and file.
    pub data_chunk_index: i64,
    /// See `data_chunk_index`.
    pub data_file_index: i64,
    /// Its global rows, [from, to).
    pub dataset_from_index: i64,
    /// See `dataset_from_index`.
    pub dataset_to_index: i64,
    /// Per camera key (`observation.images.<name>`), in the export's order.
    pub videos: Vec<VideoSpan>,
    /// Its number in the recorded dataset.
    pub source_episode: i64,
    /// Its marked outcome (`success`, `failure`), or empty.
    pub outcome: String,
}

/// Writes `meta/episodes/chunk-000/file-000.parquet` for `rows`, with `video_keys` naming the videos' columns.
/// Besides LeRobot's columns it carries `dexmouse/source_episode` and `dexmouse/outcome`.
pub fn write_episodes(path: &Path, rows: &[EpisodeRow], video_keys: &[String]) -> Result<(), TableError> {
    let mut fields = vec![Field::new("episode_index", DataType::Int64, false)];
    let mut columns: Vec<ArrayRef> = vec![Arc::new(rows.iter().map(|r| r.episode_index).collect::<Int64Array>())];
    let mut tasks = ListBuilder::new(StringBuilder::new());
    for r in rows {
        tasks.values().append_value(&r.task);
        tasks.append(true);
    }
    let tasks = tasks.finish();
    fields.push(Field::new("tasks", tasks.data_type().clone(), false));
    columns.push(Arc::new(tasks));
    let mut push = |name: String, data_type: DataType, column: ArrayRef| {
        fields.push(Field::new(name, data_type, false));
        columns.push(column);
    };
    let int = |f: &dyn Fn(&EpisodeRow) -> i64| -> ArrayRef { Arc::new(rows.iter().map(f).collect::<Int64Array>()) };
    let float = |f: &dyn Fn(&EpisodeRow) -> f64| -> ArrayRef { Arc::new(rows.iter().map(f).collect::<Float64Array>()) };
    push("length".into(), DataType::Int64, int(&|r| r.length));
    push("data/chunk_index".into(), DataType::Int64, int(&|r| r.data_chunk_index));
    push("data/file_index".into(), DataType::Int64, int(&|r| r.data_file_index));
    push("dataset_from_index".into(), DataType::Int64, int(&|r| r.dataset_from_index));
    push("dataset_to_index".into(), DataType::Int64, int(&|r| r.dataset_to_index));
    push("meta/episodes/chunk_index".into(), DataType::Int64, int(&|_| 0));
    push("meta/episodes/file_index".into(), DataType::Int64, int(&|_| 0));
    for (k, key) in video_keys.iter().enumerate() {
        push(format!("videos/{key}/chunk_index"), DataType::Int64, int(&|r| r.videos[k].chunk_index));
        push(format!("videos/{key}/file_index"), DataType::Int64, int(&|r| r.videos[k].file_index));
        push(format!("videos/{key}/from_timestamp"), DataType::Float64, float(&|r| r.videos[k].from_timestamp));
        push(format!("videos/{key}/to_timestamp"), DataType::Float64, float(&|r| r.videos[k].to_timestamp));
    }
    push("dexmouse/source_episode".into(), DataType::Int64, int(&|r| r.source_episode));
    let outcome: ArrayRef = Arc::new(rows.iter().map(|r| Some(r.outcome.as_str())).collect::<StringArray>());
    push("dexmouse/outcome".into(), DataType::Utf8, outcome);
    let batch = RecordBatch::try_new(Arc::new(Schema::new(fields)), columns)?;
    write_table(path, &batch, None)
}
