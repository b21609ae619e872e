//! Frames on the controller's serial line: `0xA5 0x5A LEN PAYLOAD CRC16`, and a parser that
//! resynchronises after garbage, cut frames and bad checksums (a UART picks up noise when a
//! motor starts, and a controller that resets mid-frame sends half of one).

/// The two bytes that start every frame.
pub const SYNC: [u8; 2] = [0xA5, 0x5A];
/// Largest payload a frame carries (its length is one byte).
pub const MAX_PAYLOAD: usize = 255;
/// Bytes a frame adds to its payload: sync, length, CRC.
pub const OVERHEAD: usize = 5;

/// CRC-16/CCITT-FALSE (polynomial 0x1021, initial 0xFFFF, no reflection): the one nanopb
/// users and most microcontroller libraries have at hand.
pub fn crc16(bytes: &[u8]) -> u16 {
    let mut crc: u16 = 0xFFFF;
    for &b in bytes {
        crc ^= u16::from(b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 { (crc << 1) ^ 0x1021 } else { crc << 1 };
        }
    }
    crc
}

/// Why a payload cannot be framed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// Empty or longer than a frame holds.
    #[error("a frame carries 1 to {MAX_PAYLOAD} bytes, not {0}")]
    Length(usize),
}

/// `payload` as one frame.
pub fn frame(payload: &[u8]) -> Result<Vec<u8>, FrameError> {
    if payload.is_empty() || payload.len() > MAX_PAYLOAD {
        return Err(FrameError::Length(payload.len()));
    }
    let mut out = Vec::with_capacity(payload.len() + OVERHEAD);
    out.extend_from_slice(&SYNC);
    out.push(payload.len() as u8);
    out.extend_from_slice(payload);
    let crc = crc16(&out[2..]);
    out.extend_from_slice(&crc.to_le_bytes());
    Ok(out)
}

/// Counts of what the parser skipped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ParseCounts {
    /// Frames delivered.
    pub frames: u64,
    /// Frames dropped for a bad checksum or a zero length.
    pub bad_frames: u64,
    /// Bytes skipped while looking for a sync.
    pub garbage_bytes: u64,
}

/// A byte-stream parser: feed it whatever arrived, take the payloads of whole, valid frames.
#[derive(Debug, Default)]
pub struct Deframer {
    buf: Vec<u8>,
    /// What was delivered and skipped so far.
    pub counts: ParseCounts,
}

impl Deframer {
    /// Adds `bytes` and returns the payloads of every frame completed by them, in order.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<Vec<u8>> {
        self.buf.extend_from_slice(bytes);
        let mut out = Vec::new();
        let mut start = 0;
        loop {
            let rest = &self.buf[start..];
            // Find the next sync; bytes before it are garbage (keep a lone trailing 0xA5).
            let Some(at) = rest.windows(2).position(|w| w == SYNC) else {
                let keep = usize::from(rest.last() == Some(&SYNC[0]));
                self.counts.garbage_bytes += (rest.len() - keep) as u64;
                start = self.buf.len() - keep;
                break;
            };
            self.counts.garbage_bytes += at as u64;
            let f = &rest[at..];
            if f.len() < 3 {
                start += at;
                break;
            }
            let len = usize::from(f[2]);
            if len == 0 {
                // Not a frame: skip this sync and look again.
                self.counts.bad_frames += 1;
                start += at + 2;
                continue;
            }
            if f.len() < len + OVERHEAD {
                start += at;
                break;
            }
            let crc = u16::from_le_bytes([f[3 + len], f[4 + len]]);
            if crc16(&f[2..3 + len]) == crc {
                out.push(f[3..3 + len].to_vec());
                self.counts.frames += 1;
                start += at + len + OVERHEAD;
            } else {
                // A cut or corrupted frame: its sync may have been noise, so resume right
                // after it rather than after its claimed length (a real frame may start inside).
                self.counts.bad_frames += 1;
                start += at + 2;
            }
        }
        self.buf.drain(..start);
        out
    }

    /// The line went quiet with a frame unfinished: its length was noise (a real frame's bytes
    /// arrive back to back). Drops that start and parses what followed it.
    pub fn idle(&mut self) -> Vec<Vec<u8>> {
        if self.buf.len() >= 3 && self.buf[..2] == SYNC {
            self.counts.bad_frames += 1;
            self.buf.drain(..2);
            return self.push(&[]);
        }
        Vec::new()
    }

    /// Bytes held for an unfinished frame.
    pub fn pending(&self) -> usize {
        self.buf.len()
    }

    /// Drops a partial frame left over (a datagram is whole or nothing), counting it as garbage.
    pub fn discard_partial(&mut self) {
        self.counts.garbage_bytes += self.buf.len() as u64;
        self.buf.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn the_crc_is_ccitt_false() {
        assert_eq!(crc16(b"123456789"), 0x29B1);
    }

    #[test]
    fn frames_survive_garbage_cuts_and_corruption() {
        let (a, b, c) = (frame(b"first").unwrap(), frame(&[7u8; 200]).unwrap(), frame(b"third").unwrap());
        let mut stream = vec![0x00, 0xA5, 0x13, 0x5A];
        stream.extend_from_slice(&a);
        // A frame cut off by a controller reset, then a corrupted one.
        stream.extend_from_slice(&b[..50]);
        let mut bad = c.clone();
        bad[5] ^= 0x40;
        stream.extend_from_slice(&bad);
        stream.extend_from_slice(&b);
        stream.extend_from_slice(&c);
        // Fed a byte at a time, as a UART delivers it.
        let mut d = Deframer::default();
        let mut got = Vec::new();
        for byte in &stream {
            got.extend(d.push(std::slice::from_ref(byte)));
        }
        assert_eq!(got, vec![b"first".to_vec(), vec![7u8; 200], b"third".to_vec()]);
        assert_eq!(d.counts.frames, 3);
        assert!(d.counts.bad_frames >= 2, "{:?}", d.counts);
        assert!(d.counts.garbage_bytes >= 4, "{:?}", d.counts);
        assert_eq!(frame(&[]), Err(FrameError::Length(0)));
        assert_eq!(frame(&[0; 256]), Err(FrameError::Length(256)));
        // A noise sync claiming a long frame holds the next real one until the line idles.
        let mut held = vec![0xA5, 0x5A, 0x30];
        held.extend(frame(b"late").unwrap());
        assert!(d.push(&held).is_empty() && d.pending() > 0);
        assert_eq!(d.idle(), vec![b"late".to_vec()]);
        assert_eq!(d.pending(), 0);
    }

    /// Whether `want` appears in `got` in order, other items allowed between.
    fn in_order_within(want: &[Vec<u8>], got: &[Vec<u8>]) -> bool {
        let mut rest = got.iter();
        want.iter().all(|w| rest.any(|g| g == w))
    }

    /// Line noise rich in the sync's bytes, so it forms false syncs with random lengths.
    fn noise() -> impl Strategy<Value = Vec<u8>> {
        proptest::collection::vec(prop_oneof![Just(SYNC[0]), Just(SYNC[1]), any::<u8>()], 0..24)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2048))]

        #[test]
        fn every_frame_between_random_noise_is_found(
            payloads in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 1..64), 1..8),
            noise in proptest::collection::vec(noise(), 8),
            chunk in 1usize..40,
        ) {
            let mut stream = Vec::new();
            for (p, n) in payloads.iter().zip(&noise) {
                stream.extend_from_slice(n);
                stream.extend_from_slice(&frame(p).unwrap());
            }
            stream.extend_from_slice(&noise[7]);
            let mut d = Deframer::default();
            let mut got: Vec<Vec<u8>> = stream.chunks(chunk).flat_map(|c| d.push(c)).collect();
            // The line goes quiet: a false sync whose length ran past the end lets go.
            loop {
                let before = d.pending();
                got.extend(d.idle());
                if d.pending() == before {
                    break;
                }
            }
            // A real frame may be lost only where noise formed a frame with a valid CRC (one
            // false sync in 65,536), and then that false frame was delivered.
            let extras = got.iter().filter(|g| !payloads.contains(g)).count();
            prop_assert!(in_order_within(&payloads, &got) || extras > 0, "lost a frame: {:?} from {:?}", got, payloads);
        }

        #[test]
        fn any_bytes_never_panic_and_the_buffer_stays_small(bytes in proptest::collection::vec(any::<u8>(), 0..2000)) {
            let mut d = Deframer::default();
            for c in bytes.chunks(7) {
                d.push(c);
                prop_assert!(d.buf.len() <= MAX_PAYLOAD + OVERHEAD);
            }
        }
    }
}
