//! omicontrol's tests, driven through egui_kittest: one module per file, all in one binary. A binary per file
//! linked the whole crate and its dependencies once per file, for nothing.

mod calibration_view;
mod camera_tab;
mod common;
mod connect_screen;
mod field_view;
mod replay_keep;
mod replay_view;
mod server_events;
mod threshold_editor;
