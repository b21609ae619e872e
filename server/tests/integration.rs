//! omicam's integration tests: one module per file, all in one binary. A binary per file
//! linked the whole crate and its dependencies once per file, for nothing.

mod accepted_configs;
mod calibration;
mod cli;
mod decode_ahead;
mod exposure;
mod faults;
mod field_files;
mod localise;
mod mirror_circle;
mod pipeline;
mod real_frames;
mod recording;
mod support;
mod waiting_source;
mod world_vision;
