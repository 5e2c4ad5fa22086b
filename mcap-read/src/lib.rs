//! Reading MCAP files that come from outside (expert demonstrations, glide recordings)
//! without trusting their lengths. mcap's `MessageStream` sets no record-length limit
//! inside chunks, so one corrupted length makes it allocate without bound and abort
//! (found by the fuzz tests of both readers). Here the top-level records are walked
//! first, refusing any that runs past the file or whose chunk declares more than
//! [`MAX_CHUNK_BYTES`] decompressed, and the records are then read with mcap's sans-io
//! reader under a record-length limit.

use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

/// Largest decompressed chunk accepted.
pub const MAX_CHUNK_BYTES: u64 = 1 << 30;
/// Longest record accepted inside a chunk, unless the file itself is longer.
const MAX_RECORD_BYTES: usize = 16 << 20;
const MCAP_MAGIC_LEN: usize = 8;
const OP_CHUNK: u8 = 0x06;
/// MCAP's leading magic (format version 0).
const MAGIC: &[u8; MCAP_MAGIC_LEN] = b"\x89MCAP0\r\n";

#[derive(Debug, thiserror::Error)]
pub enum McapReadError {
    #[error("not an MCAP file: it does not begin with MCAP's magic bytes")]
    NoMagic,
    #[error("not a readable MCAP file: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error("record at byte {offset} declares {length} bytes but only {available} follow: the file is truncated or corrupted")]
    RecordOverrun { offset: usize, length: u64, available: usize },
    #[error("chunk at byte {offset} declares {size} decompressed bytes, more than the {MAX_CHUNK_BYTES}-byte limit")]
    ChunkTooLarge { offset: usize, size: u64 },
}

/// Call `visit` with every record of `bytes`, in file order (chunks' records included).
/// The first error, `visit`'s or the file's, ends the walk.
pub fn for_each_record<E: From<McapReadError>>(bytes: &[u8], mut visit: impl FnMut(Record<'_>) -> Result<(), E>) -> Result<(), E> {
    if !bytes.starts_with(MAGIC) {
        return Err(McapReadError::NoMagic.into());
    }
    check_record_sizes(bytes)?;
    let options = LinearReaderOptions::default().with_record_length_limit(bytes.len().max(MAX_RECORD_BYTES));
    let mut reader = LinearReader::new_with_options(options);
    let mut rest = bytes;
    while let Some(event) = reader.next_event() {
        match event.map_err(McapReadError::from)? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
            }
            LinearReadEvent::Record { data, opcode } => visit(mcap::parse_record(opcode, data).map_err(McapReadError::from)?)?,
        }
    }
    Ok(())
}

/// Walk the top-level records (opcode u8, length u64 LE, body) between the leading and
/// trailing magic, refusing any whose length runs past the file or whose chunk declares
/// more than [`MAX_CHUNK_BYTES`] decompressed.
fn check_record_sizes(bytes: &[u8]) -> Result<(), McapReadError> {
    let end = bytes.len().saturating_sub(MCAP_MAGIC_LEN);
    let mut at = MCAP_MAGIC_LEN;
    while at + 9 <= end {
        let length = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().expect("8 bytes"));
        let body = at + 9;
        let available = end - body;
        if length > available as u64 {
            return Err(McapReadError::RecordOverrun { offset: at, length, available });
        }
        // A chunk body starts with start time, end time, then the decompressed size.
        if bytes[at] == OP_CHUNK && length >= 24 {
            let size = u64::from_le_bytes(bytes[body + 16..body + 24].try_into().expect("8 bytes"));
            if size > MAX_CHUNK_BYTES {
                return Err(McapReadError::ChunkTooLarge { offset: at, size });
            }
        }
        at = body + length as usize;
    }
    Ok(())
}

/// Byte offset of the first chunk record of an MCAP file, for tests that damage one.
pub fn first_chunk_offset(bytes: &[u8]) -> Option<usize> {
    let mut at = MCAP_MAGIC_LEN;
    while at + 9 <= bytes.len() {
        if bytes[at] == OP_CHUNK {
            return Some(at);
        }
        let length = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().ok()?) as usize;
        at = at.checked_add(9 + length)?;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A valid file: one message on one channel.
    fn sample() -> Vec<u8> {
        let mut out = std::io::Cursor::new(Vec::new());
        let mut w = mcap::Writer::new(&mut out).unwrap();
        let schema = w.add_schema("s", "jsonschema", b"{}").unwrap();
        let channel = w.add_channel(schema, "/t", "json", &Default::default()).unwrap();
        w.write_to_known_channel(&mcap::records::MessageHeader { channel_id: channel, sequence: 1, log_time: 0, publish_time: 0 }, b"{\"a\":1}").unwrap();
        w.finish().unwrap();
        drop(w);
        out.into_inner()
    }

    fn messages(bytes: &[u8]) -> Result<Vec<Vec<u8>>, McapReadError> {
        let mut out = Vec::new();
        for_each_record(bytes, |r| {
            if let Record::Message { data, .. } = r {
                out.push(data.into_owned());
            }
            Ok::<(), McapReadError>(())
        })?;
        Ok(out)
    }

    #[test]
    fn a_valid_file_reads_and_damaged_lengths_are_refused_before_anything_is_allocated() {
        let bytes = sample();
        assert_eq!(messages(&bytes).unwrap(), vec![b"{\"a\":1}".to_vec()]);
        assert!(matches!(messages(b"time,lat\n0,1\n"), Err(McapReadError::NoMagic)));
        assert!(matches!(messages(&bytes[..bytes.len() - 20]), Err(McapReadError::RecordOverrun { .. })));
        let mut huge = bytes.clone();
        let at = first_chunk_offset(&huge).expect("a chunk");
        huge[at + 1..at + 9].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(matches!(messages(&huge), Err(McapReadError::RecordOverrun { length: u64::MAX, .. })));
    }
}
