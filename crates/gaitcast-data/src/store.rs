//! Parquet I/O of canonical sequences and the opened dataset folder.
//!
//! One Parquet file per sequence, one row per sample:
//! `dataset, user, sequence, condition, t, <features as f32>, label (i8, −1 = excluded),
//! activity (u16)`. The rate is also stored in the file's key-value metadata. Every file is
//! written to a temporary name and renamed into place, so a crash never leaves half a file under
//! its real name.

use crate::error::DataError;
use crate::manifest::{self, Manifest, SequenceEntry};
use crate::schema::{Label, Sequence, UserId};
use arrow::array::{
    Array, ArrayRef, Float32Array, Float64Array, Int8Array, RecordBatch, StringArray, UInt16Array,
};
use arrow::datatypes::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Sub-folder of a dataset holding the sequence files.
pub const SEQUENCES_DIR: &str = "sequences";

const RATE_KEY: &str = "gaitcast.rate_hz";
const FIXED_COLUMNS: [&str; 5] = ["dataset", "user", "sequence", "condition", "t"];

/// Writes `bytes` to `path` atomically and durably: [`gaitcast_layout::fs::write_atomic`] (a
/// temporary sibling, fsynced, renamed into place, the folder fsynced).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DataError> {
    gaitcast_layout::fs::write_atomic(path, bytes).map_err(|e| DataError::io(e.path, e.source))
}

/// Encodes `seq` (of dataset `dataset`) as Parquet bytes.
pub fn encode_sequence(dataset: &str, seq: &Sequence) -> Result<Vec<u8>, DataError> {
    let here = PathBuf::from(format!("<sequence {}>", seq.id));
    seq.check_shape()
        .map_err(|m| DataError::invalid(&here, m))?;
    let n = seq.len();
    let mut fields = vec![
        Field::new("dataset", DataType::Utf8, false),
        Field::new("user", DataType::Utf8, false),
        Field::new("sequence", DataType::Utf8, false),
        Field::new("condition", DataType::Utf8, false),
        Field::new("t", DataType::Float64, false),
    ];
    let mut cols: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from(vec![dataset; n])),
        Arc::new(StringArray::from(vec![seq.user.as_str(); n])),
        Arc::new(StringArray::from(vec![seq.id.as_str(); n])),
        Arc::new(StringArray::from(vec![seq.condition.as_str(); n])),
        Arc::new(Float64Array::from_iter_values(
            (0..n).map(|i| i as f64 / seq.rate_hz),
        )),
    ];
    for (name, col) in seq.feature_names.iter().zip(&seq.columns) {
        fields.push(Field::new(name, DataType::Float32, false));
        cols.push(Arc::new(Float32Array::from(col.clone())));
    }
    fields.push(Field::new("label", DataType::Int8, false));
    cols.push(Arc::new(Int8Array::from_iter_values(
        seq.labels.iter().map(|l| l.code()),
    )));
    fields.push(Field::new("activity", DataType::UInt16, false));
    cols.push(Arc::new(UInt16Array::from(seq.activity.clone())));
    let schema = Arc::new(
        Schema::new(fields).with_metadata(
            [(RATE_KEY.to_string(), seq.rate_hz.to_string())]
                .into_iter()
                .collect::<std::collections::HashMap<String, String>>(),
        ),
    );
    let batch = RecordBatch::try_new(schema.clone(), cols).map_err(|source| DataError::Arrow {
        path: here.clone(),
        source,
    })?;
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .build();
    let mut buf = Vec::new();
    let mut w = ArrowWriter::try_new(&mut buf, schema, Some(props)).map_err(|source| {
        DataError::Parquet {
            path: here.clone(),
            source,
        }
    })?;
    w.write(&batch).map_err(|source| DataError::Parquet {
        path: here.clone(),
        source,
    })?;
    w.close().map_err(|source| DataError::Parquet {
        path: here.clone(),
        source,
    })?;
    Ok(buf)
}

/// Writes `seq` to `path` atomically.
pub fn write_sequence(path: &Path, dataset: &str, seq: &Sequence) -> Result<(), DataError> {
    let bytes = encode_sequence(dataset, seq)?;
    write_atomic(path, &bytes)
}

/// Reads one sequence file, checking its schema and every label code.
pub fn read_sequence(path: &Path) -> Result<Sequence, DataError> {
    let file = std::fs::File::open(path).map_err(|e| DataError::io(path, e))?;
    let pq = |source| DataError::Parquet {
        path: path.to_path_buf(),
        source,
    };
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(pq)?;
    let schema = builder.schema().clone();
    let rate_hz: f64 = schema
        .metadata()
        .get(RATE_KEY)
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| DataError::invalid(path, format!("missing metadata {RATE_KEY}")))?;
    let names: Vec<String> = schema.fields().iter().map(|f| f.name().clone()).collect();
    if names.len() < FIXED_COLUMNS.len() + 2
        || names[..FIXED_COLUMNS.len()] != FIXED_COLUMNS
        || names[names.len() - 2] != "label"
        || names[names.len() - 1] != "activity"
    {
        return Err(DataError::invalid(
            path,
            format!("columns {names:?} are not the canonical sequence schema"),
        ));
    }
    let feature_names: Vec<String> = names[FIXED_COLUMNS.len()..names.len() - 2].to_vec();
    let reader = builder.build().map_err(pq)?;
    let mut columns: Vec<Vec<f32>> = vec![Vec::new(); feature_names.len()];
    let mut labels = Vec::new();
    let mut activity = Vec::new();
    let (mut user, mut id, mut condition) = (None, None, None);
    for batch in reader {
        let batch = batch.map_err(|source| DataError::Arrow {
            path: path.to_path_buf(),
            source,
        })?;
        if batch.num_rows() == 0 {
            continue;
        }
        let text = |i: usize| -> Result<String, DataError> {
            let a = batch
                .column(i)
                .as_any()
                .downcast_ref::<StringArray>()
                .ok_or_else(|| {
                    DataError::invalid(path, format!("column {} is not text", names[i]))
                })?;
            Ok(a.value(0).to_string())
        };
        user.get_or_insert(text(1)?);
        id.get_or_insert(text(2)?);
        condition.get_or_insert(text(3)?);
        for (f, col) in columns.iter_mut().enumerate() {
            let i = FIXED_COLUMNS.len() + f;
            let a = batch
                .column(i)
                .as_any()
                .downcast_ref::<Float32Array>()
                .ok_or_else(|| {
                    DataError::invalid(path, format!("column {} is not f32", names[i]))
                })?;
            col.extend_from_slice(a.values());
        }
        let l = batch
            .column(names.len() - 2)
            .as_any()
            .downcast_ref::<Int8Array>()
            .ok_or_else(|| DataError::invalid(path, "column label is not i8"))?;
        for (row, code) in l.values().iter().enumerate() {
            labels.push(Label::from_code(*code).ok_or_else(|| {
                DataError::invalid(
                    path,
                    format!(
                        "row {}: label code {code} is not a class",
                        labels.len() + row
                    ),
                )
            })?);
        }
        let a = batch
            .column(names.len() - 1)
            .as_any()
            .downcast_ref::<UInt16Array>()
            .ok_or_else(|| DataError::invalid(path, "column activity is not u16"))?;
        activity.extend_from_slice(a.values());
    }
    let user = UserId::new(user.unwrap_or_default()).map_err(|m| DataError::invalid(path, m))?;
    let seq = Sequence {
        id: id.unwrap_or_default(),
        user,
        condition: condition.unwrap_or_default(),
        rate_hz,
        feature_names,
        columns,
        labels,
        activity,
    };
    seq.check_shape().map_err(|m| DataError::invalid(path, m))?;
    Ok(seq)
}

/// An opened dataset folder: its manifest, and the sequences loaded on demand.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub dir: PathBuf,
    pub manifest: Manifest,
}

impl Dataset {
    /// Opens `dir`, reading and checking its manifest.
    pub fn open(dir: impl AsRef<Path>) -> Result<Dataset, DataError> {
        let dir = dir.as_ref().to_path_buf();
        let manifest = Manifest::read(&dir)?;
        Ok(Dataset { dir, manifest })
    }

    /// Loads one sequence by its manifest entry, checking it against the entry.
    pub fn load(&self, entry: &SequenceEntry) -> Result<Sequence, DataError> {
        let path = self.dir.join(&entry.file);
        let seq = read_sequence(&path)?;
        if seq.id != entry.id || seq.len() != entry.samples || seq.user.as_str() != entry.user {
            return Err(DataError::invalid(
                &path,
                format!(
                    "file holds sequence {} of user {} with {} samples; the manifest expects {} of {} with {}",
                    seq.id,
                    seq.user,
                    seq.len(),
                    entry.id,
                    entry.user,
                    entry.samples
                ),
            ));
        }
        Ok(seq)
    }

    /// Loads every sequence, in manifest order.
    pub fn load_all(&self) -> Result<Vec<Sequence>, DataError> {
        self.manifest
            .sequences
            .iter()
            .map(|e| self.load(e))
            .collect()
    }

    /// Recomputes the content fingerprint and compares it with the manifest's.
    pub fn verify(&self) -> Result<(), DataError> {
        let seqs = self.load_all()?;
        let fp = manifest::fingerprint(&seqs);
        if fp != self.manifest.fingerprint {
            return Err(DataError::invalid(
                self.dir.join(manifest::MANIFEST_FILE),
                format!(
                    "fingerprint {} does not match the data ({fp})",
                    self.manifest.fingerprint
                ),
            ));
        }
        Ok(())
    }
}

/// Writes a whole dataset: every sequence file, then the manifest (last, so a folder with a
/// manifest is complete). `manifest.sequences` entries are created from the sequences unless
/// the caller already filled them (the importer adds findings and raw counts); the fingerprint
/// is always recomputed.
pub fn write_dataset(
    dir: &Path,
    mut manifest: Manifest,
    seqs: &[Sequence],
) -> Result<Manifest, DataError> {
    let seq_dir = dir.join(SEQUENCES_DIR);
    std::fs::create_dir_all(&seq_dir).map_err(|e| DataError::io(&seq_dir, e))?;
    let mut entries = Vec::with_capacity(seqs.len());
    for seq in seqs {
        let file = format!("{SEQUENCES_DIR}/{}.parquet", seq.id);
        write_sequence(&dir.join(&file), &manifest.name, seq)?;
        let mut entry = SequenceEntry::describe(seq, file);
        if let Some(given) = manifest.sequences.iter().find(|e| e.id == seq.id) {
            entry.source_file = given.source_file.clone();
            entry.raw_label_counts = given.raw_label_counts.clone();
            entry.findings = given.findings.clone();
        }
        entries.push(entry);
    }
    manifest.sequences = entries;
    manifest.fingerprint = manifest::fingerprint(seqs);
    manifest.write(dir)?;
    Ok(manifest)
}
