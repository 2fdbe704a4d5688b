//! TensorBoard event files (`events.out.tfevents.<N>.<hostname>`) with scalar summaries, so
//! dashboards built for SB3's tags read our runs unchanged. `N` is the Unix second the file was
//! created, but always above every earlier file's of the run, so a clock set back cannot put a
//! resumed run's file before the one it continues (readers take the files in name order).
//!
//! The file is a sequence of records, each `u64 length (LE)`, `u32 masked CRC-32C of the length
//! bytes`, `data`, `u32 masked CRC-32C of data`; `data` is an `Event` protobuf. The first event
//! carries `file_version = "brain.Event:2"`, which readers check before trusting the file.
use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// The `file_version` of the first event: the record format readers expect.
pub const FILE_VERSION: &str = "brain.Event:2";

/// `tensorflow.Event`, reduced to the fields a scalar log needs.
#[derive(Clone, PartialEq, prost::Message)]
pub struct Event {
    /// Seconds since the Unix epoch when the event was written.
    #[prost(double, tag = "1")]
    pub wall_time: f64,
    /// The x coordinate of the summary's values (env steps here, as SB3 logs them).
    #[prost(int64, tag = "2")]
    pub step: i64,
    /// Set on the first event of a file only.
    #[prost(string, optional, tag = "3")]
    pub file_version: Option<String>,
    /// The scalars of this step.
    #[prost(message, optional, tag = "5")]
    pub summary: Option<Summary>,
}

/// `tensorflow.Summary`: the values logged at one step.
#[derive(Clone, PartialEq, prost::Message)]
pub struct Summary {
    /// One entry per tag.
    #[prost(message, repeated, tag = "1")]
    pub value: Vec<Value>,
}

/// `tensorflow.Summary.Value` with the legacy `simple_value` scalar, which every reader accepts.
#[derive(Clone, PartialEq, prost::Message)]
pub struct Value {
    /// The scalar's name, e.g. `train/value_loss`.
    #[prost(string, tag = "1")]
    pub tag: String,
    /// The scalar.
    #[prost(float, optional, tag = "2")]
    pub simple_value: Option<f32>,
}

/// The checksum of a record field: CRC-32C, rotated right by 15 bits plus a constant, so a CRC
/// computed over data that itself holds CRCs does not degenerate.
pub fn masked_crc32c(bytes: &[u8]) -> u32 {
    let crc = crc32c::crc32c(bytes);
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// One framed record around `data`.
pub fn record(data: &[u8]) -> Vec<u8> {
    let len = (data.len() as u64).to_le_bytes();
    let mut out = Vec::with_capacity(data.len() + 16);
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc32c(&len).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc32c(data).to_le_bytes());
    out
}

/// Appends scalar events to a new events file in a run directory.
pub struct EventWriter {
    file: BufWriter<File>,
    path: PathBuf,
}

impl EventWriter {
    /// Creates `dir/events.out.tfevents.<N>.<hostname>` and writes its version record. A resumed
    /// run gets a new file after the old ones ([`EventWriter::resume`] first drops their events
    /// past the checkpoint).
    pub fn create(dir: &Path) -> io::Result<Self> {
        let secs = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs());
        let after = event_files(dir)?.iter().map(|(n, _)| n + 1).max().unwrap_or(0);
        let path = dir.join(format!("events.out.tfevents.{}.{}", secs.max(after), hostname()));
        // Append, not truncate: a resume within the same second continues the file instead of
        // wiping the events written before it (a second version record is harmless).
        let file = OpenOptions::new().create(true).append(true).open(&path)?;
        let mut writer = Self {
            file: BufWriter::new(file),
            path,
        };
        writer.write(&Event {
            wall_time: wall_time(),
            step: 0,
            file_version: Some(FILE_VERSION.into()),
            summary: None,
        })?;
        Ok(writer)
    }

    /// Drops from the run's existing event files every event past `env_steps` (written after the
    /// checkpoint a run resumes from, by a run that then crashed) and a torn last record, each
    /// file rewritten aside and renamed, then creates the resumed run's file.
    pub fn resume(dir: &Path, env_steps: u64) -> io::Result<Self> {
        for (_, path) in event_files(dir)? {
            let bytes = std::fs::read(&path)?;
            let mut kept = Vec::with_capacity(bytes.len());
            for (data, raw) in records(&bytes) {
                let past = <Event as prost::Message>::decode(data).is_ok_and(|e| e.step > env_steps as i64);
                if !past {
                    kept.extend_from_slice(raw);
                }
            }
            if kept.len() != bytes.len() {
                crate::run_file::write_atomic(&path, &kept).map_err(io::Error::other)?;
            }
        }
        Self::create(dir)
    }

    /// The file written to.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes one event with `values` at `step` and flushes, so a crash loses nothing written
    /// and TensorBoard sees the step while the run goes.
    pub fn scalars(&mut self, step: u64, values: &[(&str, f32)]) -> io::Result<()> {
        let value = values
            .iter()
            .map(|&(tag, v)| Value {
                tag: tag.into(),
                simple_value: Some(v),
            })
            .collect();
        self.write(&Event {
            wall_time: wall_time(),
            step: step as i64,
            file_version: None,
            summary: Some(Summary { value }),
        })
    }

    fn write(&mut self, event: &Event) -> io::Result<()> {
        self.file.write_all(&record(&prost::Message::encode_to_vec(event)))?;
        self.file.flush()
    }
}

fn wall_time() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The run's event files with the number in their names, in name order.
fn event_files(dir: &Path) -> io::Result<Vec<(u64, PathBuf)>> {
    let mut files = Vec::new();
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(files),
        Err(e) => return Err(e),
    };
    for entry in entries {
        let path = entry?.path();
        let number = path
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.strip_prefix("events.out.tfevents."))
            .and_then(|rest| rest.split('.').next())
            .and_then(|n| n.parse::<u64>().ok());
        if let Some(n) = number {
            files.push((n, path));
        }
    }
    files.sort();
    Ok(files)
}

/// The whole records of an events file as (data, the record's bytes); a torn or corrupt tail
/// ends the list.
fn records(bytes: &[u8]) -> Vec<(&[u8], &[u8])> {
    let mut out = Vec::new();
    let mut at = 0usize;
    while bytes.len() - at >= 12 {
        let len_bytes: [u8; 8] = bytes[at..at + 8].try_into().expect("8 bytes");
        let Ok(len) = usize::try_from(u64::from_le_bytes(len_bytes)) else {
            break;
        };
        let Some(end) = len.checked_add(at + 16).filter(|&e| e <= bytes.len()) else {
            break;
        };
        let data = &bytes[at + 12..end - 4];
        let crc = u32::from_le_bytes(bytes[end - 4..end].try_into().expect("4 bytes"));
        if masked_crc32c(&len_bytes) != u32::from_le_bytes(bytes[at + 8..at + 12].try_into().expect("4 bytes"))
            || masked_crc32c(data) != crc
        {
            break;
        }
        out.push((data, &bytes[at..end]));
        at = end;
    }
    out
}

/// The host's name as the kernel reports it; file names must not hold a path separator.
fn hostname() -> String {
    let name = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_default();
    let name: String = name
        .trim()
        .chars()
        .filter(|c| !c.is_whitespace() && *c != '/')
        .collect();
    if name.is_empty() {
        "localhost".into()
    } else {
        name
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// CRC-32C bit by bit from the reflected Castagnoli polynomial, independent of the crate.
    fn reference_crc32c(bytes: &[u8]) -> u32 {
        let mut crc = !0u32;
        for &b in bytes {
            crc ^= u32::from(b);
            for _ in 0..8 {
                crc = if crc & 1 == 1 {
                    (crc >> 1) ^ 0x82F6_3B78
                } else {
                    crc >> 1
                };
            }
        }
        !crc
    }

    /// The mask of the format's specification: rotated right by 15 bits, plus 0xa282ead8.
    fn reference_mask(crc: u32) -> u32 {
        crc.rotate_right(15).wrapping_add(0xa282_ead8)
    }

    #[test]
    fn the_checksum_is_crc32c_masked() {
        // The CRC-32C check value of the standard test input.
        assert_eq!(reference_crc32c(b"123456789"), 0xE306_9283);
        // ((c >> 15) | (c << 17)) + 0xa282ead8 of that value, worked out by hand.
        assert_eq!(masked_crc32c(b"123456789"), 0xC78A_B0E5);
        for input in [&b""[..], b"123456789", b"brain.Event:2", &[0u8; 8], &[0xffu8; 33]] {
            assert_eq!(crc32c::crc32c(input), reference_crc32c(input));
            assert_eq!(masked_crc32c(input), reference_mask(reference_crc32c(input)));
        }
    }

    #[test]
    fn a_version_record_has_the_known_bytes() {
        let event = Event {
            wall_time: 1.5,
            step: 0,
            file_version: Some(FILE_VERSION.into()),
            summary: None,
        };
        let data = prost::Message::encode_to_vec(&event);
        // Field 1 double (tag 0x09) 1.5; step 0 is proto3's default, so absent; field 3 string
        // (0x1a) of 13 bytes.
        let mut expected_data = vec![0x09];
        expected_data.extend_from_slice(&1.5f64.to_le_bytes());
        expected_data.extend_from_slice(&[0x1a, 13]);
        expected_data.extend_from_slice(b"brain.Event:2");
        assert_eq!(data, expected_data);
        let rec = record(&data);
        let len = (expected_data.len() as u64).to_le_bytes();
        let mut expected = len.to_vec();
        expected.extend_from_slice(&reference_mask(reference_crc32c(&len)).to_le_bytes());
        expected.extend_from_slice(&expected_data);
        expected.extend_from_slice(&reference_mask(reference_crc32c(&expected_data)).to_le_bytes());
        assert_eq!(rec, expected);
        assert_eq!(&rec[..8], &[24, 0, 0, 0, 0, 0, 0, 0]);
    }

    /// A resume drops the events past its checkpoint and a torn last record from the old file,
    /// and its new file sorts after the old one even when the old one's number is ahead of the
    /// clock (a clock set back).
    #[test]
    fn a_resume_trims_the_old_events_and_files_come_in_order() {
        let dir = std::env::temp_dir().join(format!("soap-tb-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mut w = EventWriter::create(&dir).unwrap();
        for step in [100u64, 200, 300, 400] {
            w.scalars(step, &[("train/value_loss", step as f32)]).unwrap();
        }
        let first = w.path().to_path_buf();
        drop(w);
        // A future-dated name, as if the clock went back since, and a torn record at its end.
        let ahead = dir.join(format!("events.out.tfevents.{}.host", u64::MAX / 2));
        std::fs::rename(&first, &ahead).unwrap();
        let mut bytes = std::fs::read(&ahead).unwrap();
        bytes.extend_from_slice(&[7, 0, 0, 0, 0, 0, 0, 0, 1, 2]);
        std::fs::write(&ahead, &bytes).unwrap();

        let resumed = EventWriter::resume(&dir, 250).unwrap();
        let kept = std::fs::read(&ahead).unwrap();
        let steps: Vec<i64> = records(&kept)
            .iter()
            .map(|(d, _)| <Event as prost::Message>::decode(*d).unwrap().step)
            .collect();
        assert_eq!(
            steps,
            [0, 100, 200],
            "version record, then the steps up to the checkpoint"
        );
        let files: Vec<PathBuf> = event_files(&dir).unwrap().into_iter().map(|(_, p)| p).collect();
        assert_eq!(
            files,
            [ahead.clone(), resumed.path().to_path_buf()],
            "the new file comes last"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_scalar_event_encodes_tag_and_simple_value() {
        let event = Event {
            wall_time: 0.0,
            step: 300,
            file_version: None,
            summary: Some(Summary {
                value: vec![Value {
                    tag: "a".into(),
                    simple_value: Some(1.0),
                }],
            }),
        };
        let data = prost::Message::encode_to_vec(&event);
        // step 300 = varint ac 02; summary (0x2a) len 10: value (0x0a) len 8: tag (0x0a) "a",
        // simple_value (0x15) 1.0f32.
        let mut expected = vec![0x10, 0xac, 0x02, 0x2a, 10, 0x0a, 8, 0x0a, 1, b'a', 0x15];
        expected.extend_from_slice(&1.0f32.to_le_bytes());
        assert_eq!(data, expected);
    }
}
