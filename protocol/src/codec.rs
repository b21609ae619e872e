//! Framing: a varint length prefix, then that many bytes of protobuf `Envelope`.
//!
//! [`EnvelopeCodec`] is a `tokio_util::codec` codec for sockets; [`EnvelopeReader`] reads the
//! same framing from any blocking `Read` (recordings). Both accept several messages per read and
//! messages split over reads, and both reject a length above the maximum before allocating.

use std::io::{self, Read, Write};

use bytes::{Buf, BufMut, BytesMut};
use prost::Message;
use tokio_util::codec::{Decoder, Encoder};

use crate::pb::Envelope;

/// Default upper bound on one message: 16 MiB, far above a 1280x720 JPEG plus masks.
pub const DEFAULT_MAX_MESSAGE_BYTES: usize = 16 * 1024 * 1024;

/// A varint takes at most 10 bytes for a u64.
const MAX_VARINT_BYTES: usize = 10;

/// Why a stream of framed messages could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    /// The length prefix announced more than the configured maximum.
    #[error("message of {len} bytes exceeds the maximum of {max} bytes")]
    TooLarge {
        /// Announced length.
        len: u64,
        /// Configured maximum.
        max: usize,
    },
    /// The length prefix was not a valid varint (more than 10 bytes of continuation).
    #[error("malformed length prefix (varint longer than 10 bytes)")]
    BadLength,
    /// The bytes of one message were not a valid `Envelope`.
    #[error("message of {len} bytes is not a valid Envelope: {source}")]
    Decode {
        /// Length of the offending message.
        len: usize,
        /// What prost found wrong.
        source: prost::DecodeError,
    },
    /// The stream ended inside a message.
    #[error("stream ended inside a message ({have} of {want} bytes)")]
    Truncated {
        /// Bytes received of the message (prefix included).
        have: usize,
        /// Bytes needed.
        want: usize,
    },
    /// An outgoing message was above the maximum.
    #[error("refusing to send a message of {len} bytes (maximum {max})")]
    EncodeTooLarge {
        /// Encoded length.
        len: usize,
        /// Configured maximum.
        max: usize,
    },
    /// The underlying reader or socket failed.
    #[error("i/o error: {0}")]
    Io(#[from] io::Error),
}

/// Parses a varint at the start of `buf`: `Ok(None)` if more bytes are needed.
fn peek_varint(buf: &[u8]) -> Result<Option<(u64, usize)>, CodecError> {
    let mut value: u64 = 0;
    for (i, &b) in buf.iter().enumerate().take(MAX_VARINT_BYTES) {
        value |= u64::from(b & 0x7f) << (7 * i);
        if b & 0x80 == 0 {
            return Ok(Some((value, i + 1)));
        }
    }
    if buf.len() >= MAX_VARINT_BYTES { Err(CodecError::BadLength) } else { Ok(None) }
}

/// Tokio codec for framed `Envelope`s with a maximum message size.
#[derive(Debug, Clone)]
pub struct EnvelopeCodec {
    max_message_bytes: usize,
    max_decode_bytes: usize,
}

/// A message still arriving gets buffer for at most this much more at a time: a length prefix
/// alone never makes the reader allocate the whole message.
const RESERVE_STEP: usize = 64 * 1024;

impl Default for EnvelopeCodec {
    fn default() -> Self {
        Self::new(DEFAULT_MAX_MESSAGE_BYTES)
    }
}

impl EnvelopeCodec {
    /// A codec that rejects messages longer than `max_message_bytes`.
    pub fn new(max_message_bytes: usize) -> Self {
        Self { max_message_bytes, max_decode_bytes: max_message_bytes }
    }

    /// Lowers (or raises, up to the encode limit) the largest message this codec will read: a
    /// server reads little from a client before its handshake and more once it has the token.
    pub fn set_max_decode_bytes(&mut self, n: usize) {
        self.max_decode_bytes = n.min(self.max_message_bytes);
    }

    /// The largest message this codec reads now.
    pub fn max_decode_bytes(&self) -> usize {
        self.max_decode_bytes
    }

    /// The configured maximum message size.
    pub fn max_message_bytes(&self) -> usize {
        self.max_message_bytes
    }
}

impl Decoder for EnvelopeCodec {
    type Item = Envelope;
    type Error = CodecError;

    fn decode(&mut self, src: &mut BytesMut) -> Result<Option<Envelope>, CodecError> {
        let Some((len, prefix)) = peek_varint(src)? else {
            return Ok(None);
        };
        if len > self.max_decode_bytes as u64 {
            return Err(CodecError::TooLarge { len, max: self.max_decode_bytes });
        }
        let len = len as usize;
        let total = prefix + len;
        if src.len() < total {
            src.reserve((total - src.len()).min(RESERVE_STEP));
            return Ok(None);
        }
        src.advance(prefix);
        let body = src.split_to(len).freeze();
        Envelope::decode(body).map(Some).map_err(|source| CodecError::Decode { len, source })
    }

    fn decode_eof(&mut self, buf: &mut BytesMut) -> Result<Option<Envelope>, CodecError> {
        match self.decode(buf)? {
            Some(env) => Ok(Some(env)),
            None if buf.is_empty() => Ok(None),
            None => {
                let want = match peek_varint(buf) {
                    Ok(Some((len, prefix))) => prefix + len as usize,
                    _ => buf.len() + 1,
                };
                Err(CodecError::Truncated { have: buf.len(), want })
            }
        }
    }
}

impl Encoder<Envelope> for EnvelopeCodec {
    type Error = CodecError;

    fn encode(&mut self, item: Envelope, dst: &mut BytesMut) -> Result<(), CodecError> {
        encode_into(&item, dst, self.max_message_bytes)
    }
}

impl Encoder<&Envelope> for EnvelopeCodec {
    type Error = CodecError;

    fn encode(&mut self, item: &Envelope, dst: &mut BytesMut) -> Result<(), CodecError> {
        encode_into(item, dst, self.max_message_bytes)
    }
}

fn encode_into(item: &Envelope, dst: &mut BytesMut, max: usize) -> Result<(), CodecError> {
    let len = item.encoded_len();
    if len > max {
        return Err(CodecError::EncodeTooLarge { len, max });
    }
    dst.reserve(len + MAX_VARINT_BYTES);
    prost::encoding::encode_varint(len as u64, dst);
    // Cannot fail: capacity was reserved above.
    item.encode_raw(dst);
    Ok(())
}

/// Writes one framed envelope to a blocking writer (used for recordings and tests).
///
/// # Errors
/// Fails if the message is above the default maximum or the writer fails.
pub fn write_envelope<W: Write>(w: &mut W, env: &Envelope) -> Result<(), CodecError> {
    let mut buf = BytesMut::new();
    encode_into(env, &mut buf, DEFAULT_MAX_MESSAGE_BYTES)?;
    w.write_all(&buf)?;
    Ok(())
}

/// Reads framed envelopes from a blocking reader, such as a recording file.
pub struct EnvelopeReader<R> {
    inner: R,
    buf: BytesMut,
    codec: EnvelopeCodec,
    eof: bool,
}

impl<R: Read> EnvelopeReader<R> {
    /// A reader with the default maximum message size.
    pub fn new(inner: R) -> Self {
        Self::with_max(inner, DEFAULT_MAX_MESSAGE_BYTES)
    }

    /// A reader that rejects messages above `max_message_bytes`.
    pub fn with_max(inner: R, max_message_bytes: usize) -> Self {
        Self { inner, buf: BytesMut::with_capacity(8192), codec: EnvelopeCodec::new(max_message_bytes), eof: false }
    }

    /// The next envelope, `Ok(None)` at a clean end of stream.
    ///
    /// # Errors
    /// Truncation inside a message, an oversized or malformed prefix, undecodable bytes, or i/o.
    pub fn read_next(&mut self) -> Result<Option<Envelope>, CodecError> {
        loop {
            if let Some(env) = self.codec.decode(&mut self.buf)? {
                return Ok(Some(env));
            }
            if self.eof {
                return self.codec.decode_eof(&mut self.buf);
            }
            let mut chunk = [0u8; 8192];
            let n = match self.inner.read(&mut chunk) {
                Ok(n) => n,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e.into()),
            };
            if n == 0 {
                self.eof = true;
            } else {
                self.buf.put_slice(&chunk[..n]);
            }
        }
    }
}

impl<R: Read> Iterator for EnvelopeReader<R> {
    type Item = Result<Envelope, CodecError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.read_next().transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pb::{self, envelope::Body};

    fn frame(n: u64, jpeg_len: usize) -> Envelope {
        Envelope {
            request_id: 0,
            body: Some(Body::Frame(pb::Frame {
                frame_number: n,
                jpeg: vec![0xAB; jpeg_len].into(),
                width: 640,
                height: 480,
                ..Default::default()
            })),
        }
    }

    fn encode(envs: &[Envelope]) -> BytesMut {
        let mut codec = EnvelopeCodec::default();
        let mut buf = BytesMut::new();
        for e in envs {
            codec.encode(e, &mut buf).unwrap();
        }
        buf
    }

    #[test]
    fn round_trip_several_messages_in_one_read() {
        let envs = vec![frame(1, 10), frame(2, 300), frame(3, 0)];
        let mut buf = encode(&envs);
        let mut codec = EnvelopeCodec::default();
        let mut got = Vec::new();
        while let Some(e) = codec.decode(&mut buf).unwrap() {
            got.push(e);
        }
        assert_eq!(got, envs);
        assert!(buf.is_empty());
    }

    #[test]
    fn message_split_over_reads_byte_by_byte() {
        let envs = vec![frame(7, 1000), frame(8, 5)];
        let all = encode(&envs);
        let mut codec = EnvelopeCodec::default();
        let mut buf = BytesMut::new();
        let mut got = Vec::new();
        for &b in all.iter() {
            buf.put_u8(b);
            while let Some(e) = codec.decode(&mut buf).unwrap() {
                got.push(e);
            }
        }
        assert_eq!(got, envs);
    }

    #[test]
    fn oversized_prefix_is_rejected_before_allocating() {
        let mut buf = BytesMut::new();
        prost::encoding::encode_varint(1 << 40, &mut buf);
        let mut codec = EnvelopeCodec::new(1024);
        let cap_before = buf.capacity();
        match codec.decode(&mut buf) {
            Err(CodecError::TooLarge { len, max }) => {
                assert_eq!(len, 1 << 40);
                assert_eq!(max, 1024);
            }
            other => panic!("expected TooLarge, got {other:?}"),
        }
        assert!(buf.capacity() <= cap_before.max(64));
    }

    #[test]
    fn a_length_prefix_alone_reserves_one_step_and_a_lowered_limit_refuses() {
        // A client claims a message just under the limit and sends nothing more: the buffer
        // grows by one step, not by the claimed size.
        let mut buf = BytesMut::new();
        prost::encoding::encode_varint((16 << 20) - 1, &mut buf);
        let mut codec = EnvelopeCodec::default();
        assert!(codec.decode(&mut buf).unwrap().is_none());
        assert!(buf.capacity() <= RESERVE_STEP + 64, "reserved {} bytes", buf.capacity());
        // Before its handshake a client may send at most what the server allows then.
        codec.set_max_decode_bytes(64 * 1024);
        assert!(matches!(codec.decode(&mut buf), Err(CodecError::TooLarge { max: 65536, .. })));
        // The encode limit stays: frames out are larger than anything a client sends.
        assert_eq!(codec.max_message_bytes(), DEFAULT_MAX_MESSAGE_BYTES);
    }

    #[test]
    fn default_max_is_16_mib() {
        let mut buf = BytesMut::new();
        prost::encoding::encode_varint((16 * 1024 * 1024 + 1) as u64, &mut buf);
        let err = EnvelopeCodec::default().decode(&mut buf).unwrap_err();
        assert!(err.to_string().contains("exceeds the maximum of 16777216"), "{err}");
    }

    #[test]
    fn overlong_varint_is_rejected() {
        let mut buf = BytesMut::from(&[0xffu8; 11][..]);
        assert!(matches!(EnvelopeCodec::default().decode(&mut buf), Err(CodecError::BadLength)));
    }

    #[test]
    fn garbage_body_is_a_decode_error_and_the_stream_continues() {
        let mut buf = BytesMut::new();
        // Length 3, then bytes that are not a valid protobuf (field 0 is illegal).
        buf.put_slice(&[3, 0x00, 0x00, 0x00]);
        buf.extend_from_slice(&encode(&[frame(9, 1)]));
        let mut codec = EnvelopeCodec::default();
        let err = codec.decode(&mut buf).unwrap_err();
        assert!(matches!(err, CodecError::Decode { len: 3, .. }), "{err}");
        assert_eq!(codec.decode(&mut buf).unwrap(), Some(frame(9, 1)));
    }

    #[test]
    fn truncated_stream_is_reported_at_eof() {
        let all = encode(&[frame(1, 100)]);
        let cut = &all[..all.len() - 10];
        let mut reader = EnvelopeReader::new(cut);
        match reader.read_next() {
            Err(CodecError::Truncated { have, want }) => {
                assert_eq!(have, all.len() - 10);
                assert_eq!(want, all.len());
            }
            other => panic!("expected Truncated, got {other:?}"),
        }
    }

    #[test]
    fn blocking_reader_reads_a_file_of_messages() {
        let envs: Vec<_> = (0..50).map(|i| frame(i, (i * 37) as usize)).collect();
        let mut file = Vec::new();
        for e in &envs {
            write_envelope(&mut file, e).unwrap();
        }
        let got: Result<Vec<_>, _> = EnvelopeReader::new(&file[..]).collect();
        assert_eq!(got.unwrap(), envs);
    }

    #[test]
    fn encoder_refuses_oversized_messages() {
        let mut codec = EnvelopeCodec::new(100);
        let mut buf = BytesMut::new();
        let err = codec.encode(frame(1, 200), &mut buf).unwrap_err();
        assert!(matches!(err, CodecError::EncodeTooLarge { .. }));
        assert!(buf.is_empty());
    }
}
