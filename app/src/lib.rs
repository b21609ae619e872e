//! omicontrol: the desktop client for tuning and debugging omicam at a venue.
//!
//! [`connection`] owns the socket on a background task and hands views decoded frames through a
//! newest-wins slot; [`views`] are structs of UI state with a `ui()` method and never touch the
//! network; [`robot::RobotScreen`] owns one robot's connection, session and views, and
//! [`app::OmicontrolApp`] switches between it and the connect screen. `--demo` embeds the omicam server
//! (the server crate as a library) on a loopback port.
//!
//! Design decision: everything the UI draws is drawn by [`app::OmicontrolApp::draw`] on a plain
//! `egui::Ui`, so the same code runs in the eframe window and in egui_kittest tests.

pub mod app;
pub mod clock;
pub mod connection;
pub mod field_track;
pub mod recent;
pub mod replay;
pub mod robot;
pub mod tuning;
pub mod views;

pub use app::OmicontrolApp;

/// Adapts the app to eframe's window.
pub struct EframeApp(pub OmicontrolApp);

impl eframe::App for EframeApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        if ctx.input(|i| i.viewport().close_requested()) && !self.0.close_allowed() {
            ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
            self.0.request_leave(&ctx, app::Leave::CloseWindow);
        }
        self.0.draw(ui);
    }
}
