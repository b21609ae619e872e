//! The robot link from the controller's side: bytes on the serial line (noise, cut frames,
//! forged lengths and CRCs) through the deframer, and each payload as a `ControllerReport`
//! turned into odometry, as the link thread does.
#![no_main]

use libfuzzer_sys::fuzz_target;
// Linked for its heap, which stops the run on an allocation over 1 GiB.
use omicron_fuzz as _;
use omicam::link::{Deframer, MAX_PAYLOAD, odometry_of};
use omicam_protocol::link::ControllerReport;
use prost::Message;

fuzz_target!(|data: &[u8]| {
    let Some((&chunk, data)) = data.split_first() else { return };
    let mut deframer = Deframer::default();
    let mut payloads = Vec::new();
    for piece in data.chunks(usize::from(chunk).max(1)) {
        payloads.extend(deframer.push(piece));
        assert!(deframer.pending() <= MAX_PAYLOAD + omicam::link::OVERHEAD, "the deframer holds only one frame");
    }
    payloads.extend(deframer.idle());
    for payload in payloads {
        assert!(payload.len() <= MAX_PAYLOAD);
        if let Ok(report) = ControllerReport::decode(payload.as_slice())
            && let Ok((delta, heading)) = odometry_of(&report)
        {
            assert!(delta.forward_cm.is_finite() && delta.left_cm.is_finite() && delta.heading_deg.is_finite());
            assert!(heading.is_none_or(f64::is_finite));
        }
    }
    // UDP carries one report per datagram, unframed.
    if let Ok(report) = ControllerReport::decode(data) {
        let _ = odometry_of(&report);
    }
});
