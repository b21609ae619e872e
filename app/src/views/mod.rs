//! Views: each is a struct holding only UI state and a `ui()` method; none touches a socket
//! (requests go through the tuning session, which the app flushes).

/// Distinct colours for things told apart by colour (robots, plotted series), in order of use.
pub const PALETTE: [egui::Color32; 6] = [
    egui::Color32::from_rgb(90, 200, 255),
    egui::Color32::from_rgb(255, 150, 80),
    egui::Color32::from_rgb(200, 120, 255),
    egui::Color32::from_rgb(120, 230, 120),
    egui::Color32::from_rgb(255, 110, 160),
    egui::Color32::from_rgb(240, 220, 90),
];

mod calibration;
mod camera;
mod camera_controls;
mod config_view;
mod connect;
mod field;
mod threshold;
mod timeline;

pub use calibration::{CalibrationView, PREVIEW_CM, Tool, dewarped_preview};
pub use camera::{CameraView, MaskStyle, Sample};
pub use camera_controls::CameraControlsView;
pub use config_view::{ConfigView, Group, KeyRow, groups};
pub use connect::{ConnectAction, ConnectView};
pub use field::{DrawnRobot, FieldAction, FieldTransform, FieldView, ROBOT_RADIUS_CM, RobotOnField, Toggles};
pub use threshold::{
    BoxList, PixelSource, RegionFit, SampledColour, ThresholdEditor, boxes_toml, convert_box, region_colours,
};
pub use timeline::{ReplayAction, ReplayAt, SPEEDS, marker_colour, replay_at, timeline_ui};
