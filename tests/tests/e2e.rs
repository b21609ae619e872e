//! The end-to-end tests: one module per file, all in one binary. A binary per file
//! linked the whole crate and its dependencies once per file, for nothing.

mod authorisation;
mod camera_controls;
mod docs;
mod frame_set;
mod hardening;
mod localisation;
mod pixels;
mod robot_link;
mod stream;
mod tuning;
