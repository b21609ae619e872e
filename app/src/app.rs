//! The application: which screen is up, the connection, and the optional embedded server.

use std::net::SocketAddr;
use std::sync::Arc;

use egui::RichText;
use omicam::net::EmbeddedServer;

use crate::connection::{Connection, Status};
use crate::recent::RecentRobots;
use crate::views::{CameraView, ConnectAction, ConnectView};

/// Top-level app state, drawn by [`OmicontrolApp::draw`] (also used by tests without eframe).
pub struct OmicontrolApp {
    runtime: Arc<tokio::runtime::Runtime>,
    /// Connect screen state.
    pub connect: ConnectView,
    /// Camera view state.
    pub camera: CameraView,
    connection: Option<Connection>,
    recent: RecentRobots,
    remember_on_connect: bool,
    embedded: Option<EmbeddedServer>,
}

impl OmicontrolApp {
    /// An app on the connect screen, remembering robots in `recent`.
    pub fn new(recent: RecentRobots) -> std::io::Result<Self> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("omicontrol-net")
            .enable_all()
            .build()?;
        Ok(Self {
            runtime: Arc::new(runtime),
            connect: ConnectView::default(),
            camera: CameraView::new(),
            connection: None,
            recent,
            remember_on_connect: false,
            embedded: None,
        })
    }

    /// Starts an embedded omicam server on a loopback port with the synthetic camera, and
    /// connects to it: the one-command demo.
    pub fn start_demo(&mut self, ctx: &egui::Context) -> std::io::Result<SocketAddr> {
        let source =
            omicam::source::open(&omicam::source::SourceSpec::Synthetic(None), None).map_err(std::io::Error::other)?;
        let mut cfg = omicam::config::Config::default();
        cfg.server.robot_name = "demo (synthetic camera)".into();
        let server = EmbeddedServer::start(cfg, source, SocketAddr::from(([127, 0, 0, 1], 0)))?;
        let addr = server.addr();
        tracing::info!("demo server on {addr}");
        let token = server.token().to_string();
        self.embedded = Some(server);
        self.connect.set_address(&addr.to_string());
        self.connect_with_token(ctx, addr.to_string(), token, false);
        Ok(addr)
    }

    /// Begins connecting to `addr`; `remember` adds it to the recent robots once connected.
    pub fn connect_to(&mut self, ctx: &egui::Context, addr: String, remember: bool) {
        let token = std::env::var("OMICAM_TOKEN").unwrap_or_default();
        self.connect_with_token(ctx, addr, token, remember);
    }

    /// Begins connecting with the robot's token (empty: watch only).
    pub fn connect_with_token(&mut self, ctx: &egui::Context, addr: String, token: String, remember: bool) {
        let repaint_ctx = ctx.clone();
        self.camera = CameraView::new();
        self.connect.connecting = true;
        self.connect.message = None;
        let conn = Connection::start(self.runtime.handle(), addr, "omicontrol".into(), token, move || {
            repaint_ctx.request_repaint()
        });
        self.connection = Some(conn);
        self.remember_on_connect = remember;
    }

    /// The connection, if any.
    pub fn connection(&self) -> Option<&Connection> {
        self.connection.as_ref()
    }

    /// Whether the camera view is up (connected).
    pub fn is_connected(&self) -> bool {
        self.connection.as_ref().is_some_and(|c| c.status() == Status::Connected)
    }

    /// Draws the whole app into `ui`.
    pub fn draw(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        // Fold connection news into the views before drawing.
        let mut closed = None;
        if let Some(conn) = &self.connection {
            match conn.status() {
                Status::Connecting => {}
                Status::Connected => {
                    if self.connect.connecting {
                        self.connect.connecting = false;
                        if self.remember_on_connect {
                            self.recent.remember(conn.addr());
                        }
                    }
                    if let Some(f) = conn.take_frame() {
                        self.camera.set_frame(&ctx, f);
                    }
                }
                Status::Closed(reason) => closed = Some((conn.addr().to_string(), reason)),
            }
        }
        if let Some((addr, reason)) = closed {
            let was_connected = !self.connect.connecting;
            self.connection = None;
            self.connect.connecting = false;
            self.connect.message = Some(if was_connected {
                format!("Disconnected from {addr}: {reason}")
            } else {
                format!("Could not connect: {reason}")
            });
        }
        if self.is_connected() {
            self.camera_screen(ui);
        } else {
            egui::CentralPanel::default().show(ui, |ui| {
                if let Some(ConnectAction::Connect(addr)) = self.connect.ui(ui, &self.recent.addresses.clone()) {
                    self.connect_to(&ctx, addr, true);
                }
            });
        }
    }

    fn camera_screen(&mut self, ui: &mut egui::Ui) {
        let Some(conn) = &self.connection else { return };
        let welcome = conn.welcome().unwrap_or_default();
        let link = conn.link_stats();
        let mut disconnect = false;
        egui::Panel::top("toolbar").show(ui, |ui| {
            ui.horizontal(|ui| {
                ui.label(RichText::new(&welcome.robot_name).strong());
                ui.separator();
                self.camera.toolbar_ui(ui);
                ui.separator();
                if ui.button("Disconnect").clicked() {
                    disconnect = true;
                }
            });
        });
        egui::Panel::bottom("status").show(ui, |ui| {
            let stats = self.camera.server_stats();
            ui.horizontal(|ui| {
                ui.label(format!("{} · omicam {}", conn.addr(), welcome.server_version));
                ui.separator();
                ui.label(format!("frame {}", self.camera.frame_number()));
                ui.separator();
                ui.label(format!("camera {:.1} fps", stats.fps));
                ui.label(format!("received {:.1} fps", link.fps));
                ui.separator();
                ui.label(format!("{:.0} kB/s", link.bytes_per_s / 1000.0));
                ui.separator();
                ui.label(format!("latency {:.1} ms", self.camera.latency_ms()));
                if stats.dropped_frames > 0 {
                    ui.separator();
                    ui.label(format!("{} dropped", stats.dropped_frames));
                }
            });
        });
        egui::CentralPanel::default().show(ui, |ui| {
            self.camera.ui(ui, &welcome.classes);
        });
        if disconnect {
            self.connection = None;
            self.connect.message = Some("Disconnected.".into());
        }
    }
}
