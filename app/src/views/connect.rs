//! The connect screen: address and port, recent robots, and why the last attempt failed.

use egui::{Color32, RichText};
use omicam_protocol::DEFAULT_PORT;

/// What the user asked for on this screen.
#[derive(Debug, Clone, PartialEq)]
pub enum ConnectAction {
    /// Connect to this `host:port`.
    Connect(String),
}

/// UI state of the connect screen.
#[derive(Debug, Clone)]
pub struct ConnectView {
    /// Host name or IP typed by the user.
    pub host: String,
    /// TCP port.
    pub port: u16,
    /// Error or notice from the last attempt or disconnect.
    pub message: Option<String>,
    /// True while a connection attempt is running.
    pub connecting: bool,
    /// The robot's token (empty: watch only).
    pub token: String,
}

impl Default for ConnectView {
    fn default() -> Self {
        Self { host: "127.0.0.1".into(), port: DEFAULT_PORT, message: None, connecting: false, token: String::new() }
    }
}

impl ConnectView {
    /// The `host:port` the fields describe.
    pub fn address(&self) -> String {
        let host = self.host.trim();
        if host.contains(':') && !host.starts_with('[') {
            format!("[{host}]:{}", self.port)
        } else {
            format!("{host}:{}", self.port)
        }
    }

    /// Fills the fields from a `host:port` string (from the recent list).
    pub fn set_address(&mut self, addr: &str) {
        match addr.rsplit_once(':') {
            Some((h, p)) if p.parse::<u16>().is_ok() => {
                self.host = h.trim_start_matches('[').trim_end_matches(']').to_string();
                self.port = p.parse().unwrap_or(DEFAULT_PORT);
            }
            _ => self.host = addr.to_string(),
        }
    }

    /// Draws the screen; returns an action when the user asks to connect. `token_for` gives
    /// the remembered token of a recent robot.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        recent: &[String],
        token_for: &dyn Fn(&str) -> Option<String>,
    ) -> Option<ConnectAction> {
        let mut action = None;
        ui.vertical_centered(|ui| {
            ui.add_space(40.0);
            ui.heading(RichText::new("omicontrol").size(28.0));
            ui.label("Connect to a robot running omicam");
            ui.add_space(20.0);
        });
        egui::Grid::new("connect_grid").num_columns(2).spacing([12.0, 8.0]).show(ui, |ui| {
            let l = ui.label("Address");
            let edit = ui.add(egui::TextEdit::singleline(&mut self.host).desired_width(240.0)).labelled_by(l.id);
            if edit.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter)) && !self.connecting {
                action = Some(ConnectAction::Connect(self.address()));
            }
            ui.end_row();
            let l = ui.label("Port");
            ui.add(egui::DragValue::new(&mut self.port).range(1..=65535)).labelled_by(l.id);
            ui.end_row();
            let l = ui.label("Token");
            ui.add(
                egui::TextEdit::singleline(&mut self.token)
                    .password(true)
                    .hint_text("empty: watch only")
                    .desired_width(240.0),
            )
            .labelled_by(l.id)
            .on_hover_text("omicam.token next to the robot's config; remembered per robot");
            ui.end_row();
        });
        ui.add_space(8.0);
        ui.horizontal(|ui| {
            let button = ui.add_enabled(!self.connecting, egui::Button::new("Connect"));
            if button.clicked() {
                action = Some(ConnectAction::Connect(self.address()));
            }
            if self.connecting {
                ui.spinner();
                ui.label(format!("Connecting to {}…", self.address()));
            }
        });
        if let Some(msg) = &self.message {
            ui.add_space(8.0);
            ui.label(RichText::new(msg).color(Color32::from_rgb(255, 110, 90)));
        }
        if !recent.is_empty() {
            ui.add_space(16.0);
            ui.label(RichText::new("Recent robots").strong());
            for addr in recent {
                if ui.add_enabled(!self.connecting, egui::Button::new(addr.as_str())).clicked() {
                    self.set_address(addr);
                    self.token = token_for(addr).unwrap_or_default();
                    action = Some(ConnectAction::Connect(self.address()));
                }
            }
        }
        action
    }
}
