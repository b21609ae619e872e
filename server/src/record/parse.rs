//! One MCAP record parsed from its body, after every string length it claims is checked against
//! the bytes that are there. mcap's parser reserves a string's claimed length before reading it,
//! so a damaged 20-byte record claiming a 4 GiB string took 4 GiB (found by the `recording`
//! fuzz target once its heap refused such requests); on a robot with less memory the process
//! would abort.

use mcap::records::{Record, op};

/// One piece of a record's layout, as far as the strings in it.
#[derive(Clone, Copy)]
enum Piece {
    /// Fixed-size fields, this many bytes.
    Fixed(usize),
    /// A string: a u32 length, then that many bytes.
    Str,
    /// A map of strings to strings: a u32 length in bytes, then key and value strings until that
    /// many bytes are read.
    StrMap,
    /// A map of fixed-size entries of this many bytes: a u32 length in bytes, then entries until
    /// that many bytes are read.
    IntMap(usize),
}

/// The pieces up to a record's last string, for every record that holds one, and the fixed
/// fields after it that mcap slices without checking.
fn layout(op: u8) -> &'static [Piece] {
    use Piece::{Fixed, IntMap, Str, StrMap};
    match op {
        op::HEADER => &[Str, Str],
        op::SCHEMA => &[Fixed(2), Str, Str],
        op::CHANNEL => &[Fixed(4), Str, Str, StrMap],
        op::CHUNK => &[Fixed(28), Str],
        op::CHUNK_INDEX => &[Fixed(32), IntMap(10), Fixed(8), Str],
        // The data's u64 length and the CRC's 4 bytes: mcap slices `body[header..len - 4]` and
        // panics on an attachment cut inside them.
        op::ATTACHMENT => &[Fixed(16), Str, Str, Fixed(12)],
        op::ATTACHMENT_INDEX => &[Fixed(40), Str, Str],
        op::METADATA => &[Str, StrMap],
        op::METADATA_INDEX => &[Fixed(16), Str],
        _ => &[],
    }
}

/// Walks `body` as `op`'s layout; the first length that runs past the body, named.
fn check_lengths(op: u8, body: &[u8]) -> Result<(), String> {
    let mut at = 0usize;
    let u32_at = |at: usize| -> Result<usize, String> {
        let bytes = body.get(at..at + 4).ok_or_else(|| format!("it ends at byte {} inside a length", body.len()))?;
        Ok(u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]) as usize)
    };
    let string = |at: usize| -> Result<usize, String> {
        let len = u32_at(at)?;
        let left = body.len() - (at + 4);
        if len > left {
            return Err(format!("a string at byte {at} claims {len} bytes, {left} follow"));
        }
        Ok(at + 4 + len)
    };
    for piece in layout(op) {
        match *piece {
            Piece::Fixed(n) if at + n > body.len() => {
                return Err(format!("it ends at byte {} inside its fixed fields", body.len()));
            }
            Piece::Fixed(n) => at += n,
            Piece::Str => at = string(at)?,
            Piece::IntMap(entry) => {
                let len = u32_at(at)?;
                at += 4;
                // As mcap reads it: whole entries while fewer than `len` bytes are read.
                let start = at;
                while at - start < len {
                    at += entry;
                    if at > body.len() {
                        return Err(format!("a map at byte {} claims {len} bytes, the record ends first", start - 4));
                    }
                }
            }
            Piece::StrMap => {
                let len = u32_at(at)?;
                at += 4;
                // As mcap reads it: pairs while fewer than `len` bytes are read, each string
                // within the body (a pair may run past the map's own length).
                let start = at;
                while at - start < len {
                    at = string(at)?;
                    at = string(at)?;
                }
            }
        }
    }
    Ok(())
}

/// The record `op` with body `body`, or why it is damaged.
pub(super) fn record(op: u8, body: &[u8]) -> Result<Record<'_>, String> {
    check_lengths(op, body)?;
    mcap::parse_record(op, body).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    /// A record's body built piece by piece, with where each string's length lies in it.
    #[derive(Default)]
    struct Body {
        bytes: Vec<u8>,
        lengths: Vec<usize>,
    }

    impl Body {
        fn fixed(mut self, n: usize) -> Self {
            self.bytes.extend(vec![0u8; n]);
            self
        }
        fn raw(mut self, bytes: &[u8]) -> Self {
            self.bytes.extend(bytes);
            self
        }
        fn str(mut self, s: &str) -> Self {
            self.lengths.push(self.bytes.len());
            self.bytes.extend((s.len() as u32).to_le_bytes());
            self.bytes.extend(s.as_bytes());
            self
        }
        fn str_map(self, pairs: &[(&str, &str)]) -> Self {
            let len: usize = pairs.iter().map(|(k, v)| 8 + k.len() + v.len()).sum();
            pairs.iter().fold(self.raw(&(len as u32).to_le_bytes()), |b, (k, v)| b.str(k).str(v))
        }
    }

    /// Every record op with a string, well formed.
    fn records() -> Vec<(u8, Body)> {
        let map_entry = [1, 0, 9, 0, 0, 0, 0, 0, 0, 0];
        vec![
            (op::HEADER, Body::default().str("omicam").str("omicam 0.1")),
            (op::SCHEMA, Body::default().fixed(2).str("omicam.Frame").str("protobuf").raw(&[0; 4])),
            (
                op::CHANNEL,
                Body::default().fixed(4).str("/omicam/frame").str("protobuf").str_map(&[("a", "1"), ("bb", "22")]),
            ),
            (op::CHUNK, Body::default().fixed(28).str("zstd").fixed(8)),
            (
                op::CHUNK_INDEX,
                Body::default().fixed(32).raw(&10u32.to_le_bytes()).raw(&map_entry).fixed(8).str("zstd").fixed(16),
            ),
            (
                op::ATTACHMENT,
                Body::default()
                    .fixed(16)
                    .str("notes.txt")
                    .str("text/plain")
                    .raw(&3u64.to_le_bytes())
                    .raw(b"abc")
                    .fixed(4),
            ),
            (op::ATTACHMENT_INDEX, Body::default().fixed(40).str("notes.txt").str("text/plain")),
            (op::METADATA, Body::default().str("calibration").str_map(&[("model", "tan")])),
            (op::METADATA_INDEX, Body::default().fixed(16).str("calibration")),
        ]
    }

    #[test]
    fn a_string_claiming_more_than_its_record_holds_is_refused_before_allocating() {
        // The fuzz target's input: a header record whose profile claims 0xFFFFFFFE bytes.
        let mut body = 0xFFFF_FFFEu32.to_le_bytes().to_vec();
        body.extend(b"0.1\0\0\0\xff\xff\xff\x16\0\xba\xdb\xf5\x5c\x7e");
        let err = record(op::HEADER, &body).unwrap_err();
        assert!(err.contains("claims 4294967294 bytes, 16 follow"), "{err}");
    }

    #[test]
    fn well_formed_records_parse_as_mcap_parses_them() {
        for (op, body) in records() {
            let ours = record(op, &body.bytes);
            let theirs = mcap::parse_record(op, &body.bytes);
            assert!(theirs.is_ok(), "op {op:#x}: the test's record is not well formed: {theirs:?}");
            assert_eq!(format!("{ours:?}"), format!("{:?}", theirs.map_err(|e| e.to_string())), "op {op:#x}");
        }
        let body = Body::default().fixed(4).str("/omicam/frame").str("protobuf").str_map(&[("a", "1"), ("bb", "22")]);
        let Ok(Record::Channel(c)) = record(op::CHANNEL, &body.bytes) else { panic!("a channel") };
        let want: BTreeMap<String, String> = [("a".into(), "1".into()), ("bb".into(), "22".into())].into();
        assert_eq!((c.topic.as_str(), c.message_encoding.as_str(), c.metadata), ("/omicam/frame", "protobuf", want));
        // Records without strings pass through to mcap's own checks.
        assert!(record(op::FOOTER, &[0u8; 20]).is_ok());
        assert!(record(op::FOOTER, &[0u8; 19]).is_err());
    }

    #[test]
    fn every_string_of_every_record_is_checked_before_mcap_reads_it() {
        for (op, body) in records() {
            assert!(!body.lengths.is_empty());
            for &at in &body.lengths {
                let follow = body.bytes.len() - at - 4;
                for claim in [follow as u32 + 1, 0xFFFF_FFFE] {
                    let mut raised = body.bytes.clone();
                    raised[at..at + 4].copy_from_slice(&claim.to_le_bytes());
                    let err = record(op, &raised).unwrap_err();
                    assert!(err.contains(&format!("claims {claim} bytes")), "op {op:#x}, string at {at}: {err}");
                }
            }
            for cut in 0..body.bytes.len() {
                assert!(record(op, &body.bytes[..cut]).is_err(), "op {op:#x} cut to {cut} bytes parsed");
            }
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(4096))]

        /// Any bytes as any record: refused or parsed, never a panic (a damaged file must not
        /// take down the reader, the app or a replaying server).
        #[test]
        fn any_bytes_as_any_record_never_panic(op in 0u8..=0x10, body in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..80)) {
            let _ = record(op, &body);
        }

        /// Each well-formed record cut anywhere and with any byte changed: never a panic.
        #[test]
        fn damaged_records_never_panic(which in 0usize..9, at in 0usize..200, byte in proptest::prelude::any::<u8>(), cut in 0usize..200) {
            let all = records();
            let (op, body) = &all[which % all.len()];
            let mut bytes = body.bytes.clone();
            if !bytes.is_empty() {
                let i = at % bytes.len();
                bytes[i] = byte;
            }
            bytes.truncate(cut % (bytes.len() + 1));
            let _ = record(*op, &bytes);
        }
    }
}
