//! The protocol's framing and every payload a client decodes from a Frame: length-prefixed
//! envelopes fed in arbitrary chunks, then each Frame's zlib masks and JPEG as the app decodes them.
#![no_main]

use bytes::BytesMut;
use libfuzzer_sys::fuzz_target;
// Linked for its heap, which stops the run on an allocation over 1 GiB.
use omicron_fuzz as _;
use omicam_protocol::EnvelopeCodec;
use omicam_protocol::pb::envelope::Body;
use tokio_util::codec::Decoder;

fuzz_target!(|data: &[u8]| {
    let Some((&chunk, data)) = data.split_first() else { return };
    // The server's own pre-Hello limit, so a prefix claiming more is refused, not allocated.
    let mut codec = EnvelopeCodec::new(omicam::net::CONTROL_BYTES);
    codec.set_max_decode_bytes(omicam::net::PRE_HELLO_BYTES.max(64 * 1024));
    let mut buf = BytesMut::new();
    for piece in data.chunks(usize::from(chunk).max(1)) {
        buf.extend_from_slice(piece);
        loop {
            match codec.decode(&mut buf) {
                Ok(Some(env)) => payloads(env.body),
                Ok(None) => break,
                Err(_) => return,
            }
        }
    }
    let _ = codec.decode_eof(&mut buf);
});

fn payloads(body: Option<Body>) {
    let Some(Body::Frame(frame)) = body else { return };
    for m in &frame.masks {
        // Dimensions come from the message: the decoder must bound them, not trust them.
        if let Ok(pixels) = omicam_protocol::mask::decode_mask(&m.zlib, m.width, m.height) {
            assert_eq!(pixels.len(), m.width as usize * m.height as usize);
        }
    }
    if !frame.jpeg.is_empty() {
        let _ = omicam::jpeg::default_codec().decode(&frame.jpeg);
    }
}
