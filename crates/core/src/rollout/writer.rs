//! Streaming submission output.
//!
//! * `*.binproto`: a serialized `SimAgentsChallengeSubmission` (what WOSAC accepts). Scenarios
//!   are streamed as repeated field 1 and the metadata appended at the end (protobuf merges
//!   fields in any order). A proto must stay below 2 GB, so past `shard_bytes` (1.5 GB by
//!   default) the writer starts a new file and names them `NAME.binproto-00000-of-0000N`,
//!   each with the metadata, the shard layout WOSAC's packaging expects (docs/wosac.md §1.7).
//! * `*.tfrecord` (or `.tfrecord.gz`): a TFRecord with one `ScenarioRollouts` per record, for
//!   many scenarios and for our own evaluation; no metadata.
//!
//! Files are written under a temporary name and renamed by [`SubmissionWriter::finish`]; a
//! writer dropped without a successful `finish` (any error path) removes its temporaries.

use crate::error::Error;
use crate::io::RecordWriter;
use crate::proto as pb;
use crate::submission::{ScenarioRollouts, Submission, SubmissionMeta};
use prost::Message;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Output container, chosen from the file name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SubmissionFormat {
    Binproto,
    TfRecord,
}

impl SubmissionFormat {
    /// `.binproto` → Binproto; a name containing `.tfrecord` → TfRecord.
    pub fn from_path(path: &Path) -> Result<Self, Error> {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if name.ends_with(".binproto") {
            Ok(SubmissionFormat::Binproto)
        } else if name.contains(".tfrecord") {
            Ok(SubmissionFormat::TfRecord)
        } else {
            Err(Error::invalid(
                path.display().to_string(),
                "output must end in .binproto (a SimAgentsChallengeSubmission) or .tfrecord \
                 (one ScenarioRollouts per record)",
            ))
        }
    }
}

enum Sink {
    Binproto {
        meta: Vec<u8>,
        shard_bytes: u64,
        shards: Vec<PathBuf>,
        current: Option<(BufWriter<File>, u64)>,
    },
    TfRecord(RecordWriter<Box<dyn Write>>, PathBuf),
}

/// Writes scenario rollouts one at a time; see the module docs for the formats.
pub struct SubmissionWriter {
    path: PathBuf,
    sink: Option<Sink>,
    scenarios: usize,
    /// Temporary files made so far (removed on drop unless renamed).
    temps: Vec<PathBuf>,
}

impl Drop for SubmissionWriter {
    fn drop(&mut self) {
        self.sink = None; // close the files first
        for t in &self.temps {
            let _ = std::fs::remove_file(t);
        }
    }
}

const DEFAULT_SHARD_BYTES: u64 = 1_500_000_000;

impl SubmissionWriter {
    /// A writer for `path`; `meta` goes into every binproto shard.
    pub fn create(path: &Path, meta: &SubmissionMeta) -> Result<Self, Error> {
        Self::with_shard_bytes(path, meta, DEFAULT_SHARD_BYTES)
    }

    /// [`Self::create`] with a custom binproto shard size limit.
    pub fn with_shard_bytes(
        path: &Path,
        meta: &SubmissionMeta,
        shard_bytes: u64,
    ) -> Result<Self, Error> {
        let mut temps = Vec::new();
        let sink = match SubmissionFormat::from_path(path)? {
            SubmissionFormat::Binproto => Sink::Binproto {
                meta: pb::SimAgentsChallengeSubmission::from(&Submission {
                    meta: meta.clone(),
                    scenario_rollouts: vec![],
                })
                .encode_to_vec(),
                shard_bytes: shard_bytes.max(1),
                shards: vec![],
                current: None,
            },
            SubmissionFormat::TfRecord => {
                let tmp = temp_path(path, 0);
                let file = BufWriter::new(File::create(&tmp).map_err(|e| Error::io(&tmp, e))?);
                temps.push(tmp.clone());
                let w: Box<dyn Write> = if path.extension().is_some_and(|e| e == "gz") {
                    Box::new(flate2::write::GzEncoder::new(
                        file,
                        flate2::Compression::default(),
                    ))
                } else {
                    Box::new(file)
                };
                Sink::TfRecord(RecordWriter::new(w), tmp)
            }
        };
        Ok(SubmissionWriter {
            path: path.to_path_buf(),
            sink: Some(sink),
            scenarios: 0,
            temps,
        })
    }

    /// Appends one scenario's rollouts.
    pub fn push(&mut self, rollouts: &ScenarioRollouts) -> Result<(), Error> {
        let bytes = pb::ScenarioRollouts::from(rollouts).encode_to_vec();
        let Some(sink) = self.sink.as_mut() else {
            return Err(Error::invalid(
                self.path.display().to_string(),
                "writer already finished",
            ));
        };
        match sink {
            Sink::TfRecord(w, tmp) => w.write_record(&bytes).map_err(|e| Error::io(&*tmp, e))?,
            Sink::Binproto {
                meta,
                shard_bytes,
                shards,
                current,
            } => {
                let mut field = Vec::with_capacity(bytes.len() + 10);
                prost::encoding::encode_key(
                    1,
                    prost::encoding::WireType::LengthDelimited,
                    &mut field,
                );
                prost::encoding::encode_varint(bytes.len() as u64, &mut field);
                field.extend_from_slice(&bytes);
                if current
                    .as_ref()
                    .is_some_and(|(_, n)| *n > 0 && n + field.len() as u64 > *shard_bytes)
                {
                    close_shard(current, meta, shards.last())?;
                }
                if current.is_none() {
                    let tmp = temp_path(&self.path, shards.len());
                    let f = File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
                    self.temps.push(tmp.clone());
                    shards.push(tmp);
                    *current = Some((BufWriter::new(f), 0));
                }
                if let (Some((w, n)), Some(tmp)) = (current.as_mut(), shards.last()) {
                    w.write_all(&field).map_err(|e| Error::io(tmp, e))?;
                    *n += field.len() as u64;
                }
            }
        }
        self.scenarios += 1;
        Ok(())
    }

    /// Scenarios written so far.
    pub fn scenarios(&self) -> usize {
        self.scenarios
    }

    /// Flushes, renames into place and returns the files written.
    pub fn finish(mut self) -> Result<Vec<PathBuf>, Error> {
        let out = self.finish_files()?;
        self.temps.clear();
        Ok(out)
    }

    fn finish_files(&mut self) -> Result<Vec<PathBuf>, Error> {
        let Some(sink) = self.sink.take() else {
            return Ok(vec![]);
        };
        match sink {
            Sink::TfRecord(w, tmp) => {
                let mut inner = w.finish().map_err(|e| Error::io(&tmp, e))?;
                inner.flush().map_err(|e| Error::io(&tmp, e))?;
                drop(inner);
                std::fs::rename(&tmp, &self.path).map_err(|e| Error::io(&self.path, e))?;
                Ok(vec![self.path.clone()])
            }
            Sink::Binproto {
                meta,
                mut shards,
                mut current,
                ..
            } => {
                if shards.is_empty() {
                    // No scenarios: still a valid (empty) submission with metadata.
                    let tmp = temp_path(&self.path, 0);
                    File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
                    self.temps.push(tmp.clone());
                    shards.push(tmp.clone());
                    current = Some((
                        BufWriter::new(
                            std::fs::OpenOptions::new()
                                .append(true)
                                .open(&tmp)
                                .map_err(|e| Error::io(&tmp, e))?,
                        ),
                        0,
                    ));
                }
                close_shard(&mut current, &meta, shards.last())?;
                let n = shards.len();
                let mut out = Vec::with_capacity(n);
                for (i, tmp) in shards.iter().enumerate() {
                    let dest = if n == 1 {
                        self.path.clone()
                    } else {
                        let mut name = self.path.as_os_str().to_os_string();
                        name.push(format!("-{i:05}-of-{n:05}"));
                        PathBuf::from(name)
                    };
                    std::fs::rename(tmp, &dest).map_err(|e| Error::io(&dest, e))?;
                    out.push(dest);
                }
                Ok(out)
            }
        }
    }
}

fn close_shard(
    current: &mut Option<(BufWriter<File>, u64)>,
    meta: &[u8],
    path: Option<&PathBuf>,
) -> Result<(), Error> {
    let p = path.cloned().unwrap_or_default();
    if let Some((mut w, _)) = current.take() {
        w.write_all(meta).map_err(|e| Error::io(&p, e))?;
        w.flush().map_err(|e| Error::io(&p, e))?;
    }
    Ok(())
}

fn temp_path(path: &Path, shard: usize) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".tmp{}-{shard}", std::process::id()));
    path.with_file_name(name)
}

/// Reads a TFRecord of `ScenarioRollouts` written by [`SubmissionWriter`].
pub fn read_rollouts_tfrecord(path: &Path) -> Result<Vec<ScenarioRollouts>, Error> {
    let (mut records, _) = crate::io::open_records(path)?;
    let mut out = Vec::new();
    while let Some(r) = records.next_record() {
        let r = r?;
        let msg =
            pb::ScenarioRollouts::decode(r.payload.as_slice()).map_err(|e| Error::Record {
                source_name: path.display().to_string(),
                record: r.index,
                offset: r.offset,
                fault: crate::error::RecordFault::Decode {
                    message: "waymo.open_dataset.ScenarioRollouts",
                    reason: e.to_string(),
                },
            })?;
        out.push(msg.into());
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::submission::{JointScene, SimulatedTrajectory};

    fn rollouts(id: &str) -> ScenarioRollouts {
        ScenarioRollouts {
            scenario_id: id.into(),
            joint_scenes: vec![
                JointScene {
                    trajectories: vec![SimulatedTrajectory {
                        object_id: 7,
                        x: vec![1.0; 80],
                        y: vec![2.0; 80],
                        z: vec![3.0; 80],
                        heading: vec![0.5; 80],
                        ..Default::default()
                    }],
                };
                32
            ],
        }
    }

    fn tmp_dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("stopgo-writer-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn binproto_streams_scenarios_and_metadata() {
        let d = tmp_dir("bin");
        let path = d.join("sub.binproto");
        let meta = SubmissionMeta::for_method("idm", 5);
        let mut w = SubmissionWriter::create(&path, &meta).unwrap();
        w.push(&rollouts("a")).unwrap();
        w.push(&rollouts("b")).unwrap();
        assert_eq!(w.finish().unwrap(), vec![path.clone()]);
        let sub = crate::io::read_submission(&path).unwrap();
        assert_eq!(sub.meta, meta);
        assert_eq!(sub.scenario_rollouts, vec![rollouts("a"), rollouts("b")]);
        std::fs::remove_dir_all(d).ok();
    }

    #[test]
    fn binproto_shards_past_the_size_limit_and_tfrecord_round_trips() {
        let d = tmp_dir("shard");
        let path = d.join("sub.binproto");
        let meta = SubmissionMeta::for_method("cv", 0);
        let one = pb::ScenarioRollouts::from(&rollouts("a"))
            .encode_to_vec()
            .len() as u64;
        let mut w = SubmissionWriter::with_shard_bytes(&path, &meta, 2 * one + 20).unwrap();
        for id in ["a", "b", "c"] {
            w.push(&rollouts(id)).unwrap();
        }
        let files = w.finish().unwrap();
        assert_eq!(files.len(), 2);
        assert!(
            files[1]
                .to_string_lossy()
                .ends_with("sub.binproto-00001-of-00002")
        );
        let first = crate::io::read_submission(&files[0]).unwrap();
        let second = crate::io::read_submission(&files[1]).unwrap();
        assert_eq!(first.scenario_rollouts.len(), 2);
        assert_eq!(second.scenario_rollouts[0].scenario_id, "c");
        assert_eq!(second.meta, meta);

        let tf = d.join("sub.tfrecord");
        let mut w = SubmissionWriter::create(&tf, &meta).unwrap();
        w.push(&rollouts("x")).unwrap();
        w.finish().unwrap();
        assert_eq!(read_rollouts_tfrecord(&tf).unwrap(), vec![rollouts("x")]);
        assert!(SubmissionWriter::create(&d.join("sub.json"), &meta).is_err());
        std::fs::remove_dir_all(d).ok();
    }

    #[test]
    fn a_writer_dropped_on_an_error_path_leaves_no_temporaries() {
        let d = tmp_dir("drop");
        let meta = SubmissionMeta::for_method("cv", 0);
        for name in ["sub.binproto", "sub.tfrecord"] {
            let mut w = SubmissionWriter::create(&d.join(name), &meta).unwrap();
            w.push(&rollouts("a")).unwrap();
            drop(w); // e.g. `?` on a read error after some scenarios
        }
        let left: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .collect();
        assert!(left.is_empty(), "{left:?}");
        std::fs::remove_dir_all(d).ok();
    }
}
