//! omicam-core: the vision and localisation core of omicam, a pure library.
//!
//! Data flows one way: a camera [`frame`] is cropped and classified by the [`vision`] into class
//! masks and ranked blobs, dewarped from pixels to centimetres by the mirror model; the
//! [`localise`] stage turns line points into a field pose against a [`field`] model and tracks it
//! over time; [`calibrate`] fits mirror models. [`config`] is the schema that parameterises every
//! stage, with its validation.
//!
//! Design decision: no sockets, no async runtime, no threads of its own and no file reads in
//! validation, so every stage is a function of its input and config that tests, benchmarks and
//! replays can call on recorded frames. The server (`omicam`) adds sources, the frame loop and
//! the network; the synthetic world (`omicam-world`) depends on this crate, never the reverse.

pub mod atomic_file;
pub mod calibrate;
pub mod config;
pub mod coords;
pub mod exposure;
pub mod field;
pub mod frame;
pub mod jpeg;
pub mod localise;
pub mod parallel;
pub mod pipeline;
pub mod rng;
pub mod vision;

/// What a caught panic said, for a log line or an error.
pub fn panic_text(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
}
