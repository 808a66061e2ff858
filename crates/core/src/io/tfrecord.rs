//! The TFRecord container (docs/wosac.md §1.5): per record a u64 little-endian payload length, the
//! masked CRC32C of those 8 bytes, the payload, and the masked CRC32C of the payload.
//!
//! [`RecordReader`] streams records from any `Read` and checks both checksums; every framing
//! problem becomes a [`RecordFault`] tagged with the record index and byte offset, after which
//! the reader stops (records already returned stay valid).

use crate::error::{Error, RecordFault};
use std::io::{Read, Write};

/// Largest payload accepted by default: 1 GiB (a WOMD scenario is about 1 MB).
pub const DEFAULT_MAX_RECORD_BYTES: u64 = 1 << 30;

const MASK_DELTA: u32 = 0xa282_ead8;

/// TFRecord's masked CRC32C: rotate right by 15 and add a constant.
pub fn masked_crc32c(data: &[u8]) -> u32 {
    let crc = crc32c::crc32c(data);
    crc.rotate_right(15).wrapping_add(MASK_DELTA)
}

/// One record's payload and where it started.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Record {
    /// 0-based record number in the stream.
    pub index: usize,
    /// Byte offset of the record header in the (decompressed) stream.
    pub offset: u64,
    pub payload: Vec<u8>,
}

/// Streaming TFRecord reader over any byte source.
pub struct RecordReader<R> {
    src: R,
    name: String,
    index: usize,
    offset: u64,
    max_len: u64,
    failed: bool,
}

/// Reads until `buf` is full or the source ends; returns the bytes read.
fn read_full(src: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match src.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

impl<R: Read> RecordReader<R> {
    /// A reader over `src`; `name` (usually the file path) appears in every error.
    pub fn new(src: R, name: impl Into<String>) -> Self {
        RecordReader {
            src,
            name: name.into(),
            index: 0,
            offset: 0,
            max_len: DEFAULT_MAX_RECORD_BYTES,
            failed: false,
        }
    }

    /// Overrides the largest accepted payload length.
    pub fn with_max_record_bytes(mut self, max_len: u64) -> Self {
        self.max_len = max_len;
        self
    }

    /// Name given at construction.
    pub fn source_name(&self) -> &str {
        &self.name
    }

    /// Bytes of the record stream consumed so far.
    pub fn position(&self) -> u64 {
        self.offset
    }

    fn fault(&mut self, fault: RecordFault) -> Error {
        self.failed = true;
        Error::Record {
            source_name: self.name.clone(),
            record: self.index,
            offset: self.offset,
            fault,
        }
    }

    /// Reads the next record: `None` at a clean end of stream.
    pub fn next_record(&mut self) -> Option<Result<Record, Error>> {
        if self.failed {
            return None;
        }
        let io = |e: std::io::Error| RecordFault::Io(e.to_string());
        let mut header = [0u8; 12];
        let got = match read_full(&mut self.src, &mut header) {
            Ok(n) => n,
            Err(e) => return Some(Err(self.fault(io(e)))),
        };
        if got == 0 {
            return None;
        }
        if got < 12 {
            return Some(Err(self.fault(RecordFault::TruncatedHeader { got })));
        }
        let len_bytes: [u8; 8] = header[..8].try_into().expect("8 bytes");
        let stored = u32::from_le_bytes(header[8..12].try_into().expect("4 bytes"));
        let computed = masked_crc32c(&len_bytes);
        if stored != computed {
            return Some(Err(self.fault(RecordFault::LengthCrc { stored, computed })));
        }
        let length = u64::from_le_bytes(len_bytes);
        if length > self.max_len {
            return Some(Err(self.fault(RecordFault::AbsurdLength {
                length,
                limit: self.max_len,
            })));
        }
        // Grow the buffer as bytes arrive rather than trusting the length up front.
        // (at most 1 MiB reserved: a corrupt length in a compressed file costs no memory)
        let mut payload = Vec::with_capacity(length.min(1 << 20) as usize);
        let got = match (&mut self.src).take(length).read_to_end(&mut payload) {
            Ok(n) => n as u64,
            Err(e) => return Some(Err(self.fault(io(e)))),
        };
        if got < length {
            return Some(Err(self.fault(RecordFault::TruncatedPayload {
                got,
                expected: length,
            })));
        }
        let mut footer = [0u8; 4];
        match read_full(&mut self.src, &mut footer) {
            Ok(4) => {}
            Ok(got) => return Some(Err(self.fault(RecordFault::TruncatedFooter { got }))),
            Err(e) => return Some(Err(self.fault(io(e)))),
        }
        let stored = u32::from_le_bytes(footer);
        let computed = masked_crc32c(&payload);
        if stored != computed {
            return Some(Err(self.fault(RecordFault::PayloadCrc { stored, computed })));
        }
        let record = Record {
            index: self.index,
            offset: self.offset,
            payload,
        };
        self.index += 1;
        self.offset += 16 + length;
        Some(Ok(record))
    }
}

impl<R: Read> Iterator for RecordReader<R> {
    type Item = Result<Record, Error>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_record()
    }
}

/// Writes TFRecord framing around payloads.
pub struct RecordWriter<W: Write> {
    dst: W,
    records: usize,
}

impl<W: Write> RecordWriter<W> {
    pub fn new(dst: W) -> Self {
        RecordWriter { dst, records: 0 }
    }

    /// Appends one record.
    pub fn write_record(&mut self, payload: &[u8]) -> std::io::Result<()> {
        let len = (payload.len() as u64).to_le_bytes();
        self.dst.write_all(&len)?;
        self.dst.write_all(&masked_crc32c(&len).to_le_bytes())?;
        self.dst.write_all(payload)?;
        self.dst.write_all(&masked_crc32c(payload).to_le_bytes())?;
        self.records += 1;
        Ok(())
    }

    /// Records written so far.
    pub fn records(&self) -> usize {
        self.records
    }

    /// Flushes and returns the destination.
    pub fn finish(mut self) -> std::io::Result<W> {
        self.dst.flush()?;
        Ok(self.dst)
    }
}

/// Frames the payloads as one TFRecord byte buffer.
pub fn encode_records<'a>(payloads: impl IntoIterator<Item = &'a [u8]>) -> Vec<u8> {
    let mut w = RecordWriter::new(Vec::new());
    for p in payloads {
        w.write_record(p).expect("writing to a Vec cannot fail");
    }
    w.finish().expect("writing to a Vec cannot fail")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_check_value_and_mask() {
        assert_eq!(crc32c::crc32c(b"123456789"), 0xE306_9283);
        let crc = 0xE306_9283u32;
        // the mask as the spec writes it, to check the rotate_right form
        #[allow(clippy::manual_rotate)]
        let expected = ((crc >> 15) | (crc << 17)).wrapping_add(0xA282_EAD8);
        assert_eq!(masked_crc32c(b"123456789"), expected);
    }

    #[test]
    fn round_trip_several_records() {
        let payloads: Vec<Vec<u8>> = vec![vec![], b"a".to_vec(), vec![7u8; 1000]];
        let bytes = encode_records(payloads.iter().map(|p| p.as_slice()));
        assert_eq!(bytes.len(), 3 * 16 + 1001);
        let back: Vec<Record> = RecordReader::new(bytes.as_slice(), "mem")
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(back.len(), 3);
        assert_eq!(back[2].offset, 16 + 17);
        for (r, p) in back.iter().zip(&payloads) {
            assert_eq!(&r.payload, p);
        }
    }

    #[test]
    fn every_cut_is_a_typed_error_after_the_good_records() {
        let bytes = encode_records([b"first".as_slice(), b"second record".as_slice()]);
        let first_len = 16 + 5;
        for cut in 1..bytes.len() {
            let mut r = RecordReader::new(&bytes[..cut], "cut");
            let results: Vec<_> = r.by_ref().collect();
            if cut == first_len {
                assert_eq!(results.len(), 1, "clean boundary at {cut}");
                assert!(results[0].is_ok());
                continue;
            }
            let last = results.last().unwrap();
            let Err(Error::Record { record, fault, .. }) = last else {
                panic!("cut at {cut} gave {last:?}");
            };
            assert_eq!(*record, usize::from(cut > first_len));
            assert!(
                matches!(
                    fault,
                    RecordFault::TruncatedHeader { .. }
                        | RecordFault::TruncatedPayload { .. }
                        | RecordFault::TruncatedFooter { .. }
                ),
                "cut {cut}: {fault:?}"
            );
            assert_eq!(results.len(), 1 + usize::from(cut > first_len));
        }
    }

    #[test]
    fn absurd_length_is_rejected_without_allocating() {
        let len = u64::MAX.to_le_bytes();
        let mut bytes = len.to_vec();
        bytes.extend_from_slice(&masked_crc32c(&len).to_le_bytes());
        let err = RecordReader::new(bytes.as_slice(), "huge")
            .next()
            .unwrap()
            .unwrap_err();
        assert!(err.to_string().contains("exceeds the limit"), "{err}");
    }

    #[test]
    fn flipped_bytes_are_checksum_errors() {
        let bytes = encode_records([b"payload bytes".as_slice()]);
        for i in 0..bytes.len() {
            let mut b = bytes.clone();
            b[i] ^= 0x20;
            let err = RecordReader::new(b.as_slice(), "flip")
                .next()
                .unwrap()
                .unwrap_err();
            let Error::Record { fault, .. } = err else {
                panic!("{err:?}")
            };
            assert!(
                matches!(
                    fault,
                    RecordFault::LengthCrc { .. } | RecordFault::PayloadCrc { .. }
                ),
                "byte {i}: {fault:?}"
            );
        }
    }
}
