//! Messages, framing and versioning shared by the `omicam` server and the `omicontrol` app.
//!
//! The `.proto` files under `proto/` are the single source of truth; [`pb`] holds the types
//! prost generates from them. Every message on the wire is one [`pb::Envelope`] with a `oneof`
//! body, framed as a varint length prefix plus its protobuf bytes ([`codec`]). Requests carry a
//! `request_id` that their reply echoes. A recording is the same framed stream written to a
//! file, read back with [`codec::EnvelopeReader`].
//!
//! Design decision: the codec refuses any message longer than a configured maximum *before*
//! allocating for it, so a corrupt or hostile length prefix costs nothing.

pub mod codec;
mod envelope;
pub mod mask;

pub use codec::{CodecError, DEFAULT_MAX_MESSAGE_BYTES, EnvelopeCodec, EnvelopeReader, write_envelope};
pub use envelope::body_name;

/// Generated protobuf types (package `omicam.v1`).
#[allow(clippy::all, missing_docs)]
pub mod pb {
    include!(concat!(env!("OUT_DIR"), "/omicam.v1.rs"));
}

/// Protocol version spoken by this build; a server refuses a `Hello` with another one.
pub const PROTOCOL_VERSION: u32 = 1;

/// Default TCP port of the omicam server (the 2020 system's port, kept for familiarity).
pub const DEFAULT_PORT: u16 = 42708;
