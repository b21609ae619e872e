//! Messages, framing and versioning shared by the `omicam` server and the `omicontrol` app.
//!
//! The `.proto` files under `proto/` are the single source of truth; [`pb`] holds the types
//! prost generates from them. Every message on the wire is one [`pb::Envelope`] with a `oneof`
//! body, framed as a varint length prefix plus its protobuf bytes ([`codec`]). Requests carry a
//! `request_id` that their reply echoes. Recordings are MCAP files whose messages are protobuf,
//! with [`DESCRIPTORS`] embedded as their schemas.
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

/// Generated types of the link to the robot's controller (package `omicam.link.v1`,
/// `proto/robot_link.proto`).
#[allow(clippy::all, missing_docs)]
pub mod link {
    include!(concat!(env!("OUT_DIR"), "/omicam.link.v1.rs"));
}

/// Generated Foxglove schema types (package `foxglove`), for the image topic of recordings.
#[allow(clippy::all, missing_docs)]
pub mod foxglove {
    include!(concat!(env!("OUT_DIR"), "/foxglove.rs"));
}

/// The `FileDescriptorSet` of every `.proto` here (and their imports), without comments: the
/// schema that recordings embed so any protobuf tool decodes their messages.
pub const DESCRIPTORS: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/descriptors.bin"));

/// Protocol version spoken by this build; a server refuses a `Hello` with another one.
pub const PROTOCOL_VERSION: u32 = 1;

/// Default TCP port of the omicam server (the 2020 system's port, kept for familiarity).
pub const DEFAULT_PORT: u16 = 42708;
