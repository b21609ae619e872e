//! The application: the connect screen or one robot's screen, and the optional embedded server.

use std::net::SocketAddr;
use std::sync::Arc;

use omicam::config_edit::ConfigEditor;
use omicam::core::ConfigStore;
use omicam::net::EmbeddedServer;

use crate::connection::Connection;
use crate::recent::RecentRobots;
use crate::robot::{Poll, RobotScreen};
use crate::views::{ConnectAction, ConnectView};

pub use crate::robot::{Leave, Tab};

/// Which screen is up.
pub enum Screen {
    /// Choosing a robot.
    Connect,
    /// Connecting to or connected to one robot; dropped on disconnect.
    Robot(Box<RobotScreen>),
}

/// Top-level app state, drawn by [`OmicontrolApp::draw`] (also used by tests without eframe).
pub struct OmicontrolApp {
    runtime: Arc<tokio::runtime::Runtime>,
    /// Connect screen state (kept across connections: the address typed, the last message).
    pub connect: ConnectView,
    /// The screen that is up.
    pub screen: Screen,
    recent: RecentRobots,
    allow_close: bool,
    embedded: Option<EmbeddedServer>,
    demo_dir: Option<DemoDir>,
}

/// The demo server's config directory, removed when the app ends.
struct DemoDir(std::path::PathBuf);

impl DemoDir {
    fn create() -> std::io::Result<Self> {
        static COUNT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = COUNT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("omicontrol-demo-{}-{n}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        Ok(Self(dir))
    }
}

impl Drop for DemoDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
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
            screen: Screen::Connect,
            recent,
            allow_close: false,
            embedded: None,
            demo_dir: None,
        })
    }

    /// Starts an embedded omicam server on a loopback port with the synthetic camera, and
    /// connects to it: the one-command demo. The server edits a fresh copy of the shipped config
    /// in a temporary directory, so saving, reloading and venue profiles work as on a robot.
    pub fn start_demo(&mut self, ctx: &egui::Context) -> std::io::Result<SocketAddr> {
        self.start_demo_scene(ctx, None)
    }

    /// As [`OmicontrolApp::start_demo`], playing a built-in scene (e.g. `tape` to practise
    /// mirror calibration) or a scene file; `None` is `match-like`.
    pub fn start_demo_scene(&mut self, ctx: &egui::Context, scene: Option<&str>) -> std::io::Result<SocketAddr> {
        let spec = omicam::source::SourceSpec::Synthetic(scene.map(String::from));
        let source = omicam::source::open(&spec, None).map_err(std::io::Error::other)?;
        let dir = DemoDir::create()?;
        let path = dir.0.join("omicam.toml");
        let mut editor = ConfigEditor::new(omicam::config::DEFAULT_CONFIG_TOML, Some(path.clone()))
            .map_err(std::io::Error::other)?;
        let cfg = editor
            .set(&[("server.robot_name".into(), "\"demo (synthetic camera)\"".into())])
            .map_err(std::io::Error::other)?;
        editor.save().map_err(std::io::Error::other)?;
        let store = Arc::new(ConfigStore::with_editor(cfg, editor));
        let token = omicam::token::generate()?;
        let server = EmbeddedServer::start_with(store, source, SocketAddr::from(([127, 0, 0, 1], 0)), token.clone())?;
        let addr = server.addr();
        tracing::info!("demo server on {addr}, config {}", path.display());
        self.embedded = Some(server);
        self.demo_dir = Some(dir);
        self.connect.set_address(&addr.to_string());
        self.connect_with_token(ctx, addr.to_string(), token, false);
        Ok(addr)
    }

    /// Begins connecting to `addr` with the token typed on the connect screen, else the one
    /// remembered for it, else `$OMICAM_TOKEN`; `remember` adds it to the recent robots (and a
    /// token the robot accepted to its tokens) once connected.
    pub fn connect_to(&mut self, ctx: &egui::Context, addr: String, remember: bool) {
        let typed = self.connect.token.trim().to_string();
        let token = if !typed.is_empty() {
            typed
        } else if let Some(t) = self.recent.token_for(&addr) {
            t.to_string()
        } else {
            std::env::var("OMICAM_TOKEN").unwrap_or_default()
        };
        self.connect_with_token(ctx, addr, token, remember);
    }

    /// Begins connecting with the robot's token (empty: watch only); whatever screen was up
    /// (and every request of its connection) is dropped.
    pub fn connect_with_token(&mut self, ctx: &egui::Context, addr: String, token: String, remember: bool) {
        let repaint_ctx = ctx.clone();
        self.connect.connecting = true;
        self.connect.message = None;
        let conn = Connection::start(self.runtime.handle(), addr, "omicontrol".into(), token.clone(), move || {
            repaint_ctx.request_repaint()
        });
        self.screen = Screen::Robot(Box::new(RobotScreen::new(conn, token, remember)));
    }

    /// The robot screen, while connecting or connected.
    pub fn robot(&self) -> Option<&RobotScreen> {
        match &self.screen {
            Screen::Robot(r) => Some(r),
            Screen::Connect => None,
        }
    }

    /// The robot screen, mutably.
    pub fn robot_mut(&mut self) -> Option<&mut RobotScreen> {
        match &mut self.screen {
            Screen::Robot(r) => Some(r),
            Screen::Connect => None,
        }
    }

    /// The connection, if any.
    pub fn connection(&self) -> Option<&Connection> {
        self.robot().map(RobotScreen::connection)
    }

    /// Whether the camera view is up (connected).
    pub fn is_connected(&self) -> bool {
        self.robot().is_some_and(RobotScreen::is_connected)
    }

    /// Draws the whole app into `ui`.
    pub fn draw(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        if let Screen::Robot(robot) = &mut self.screen
            && let Poll::Closed(addr, reason, was_connected) = robot.poll(&ctx, &mut self.recent)
        {
            self.screen = Screen::Connect;
            self.connect.connecting = false;
            self.connect.message = Some(if was_connected {
                format!("Disconnected from {addr}: {reason}")
            } else {
                format!("Could not connect: {reason}")
            });
        }
        match &mut self.screen {
            Screen::Robot(robot) if robot.is_connected() => {
                self.connect.connecting = false;
                if let Some(leave) = robot.ui(ui) {
                    self.do_leave(&ctx, leave);
                }
            }
            _ => {
                let recent = self.recent.addresses.clone();
                let tokens = self.recent.clone();
                egui::CentralPanel::default().show(ui, |ui| {
                    if let Some(ConnectAction::Connect(addr)) =
                        self.connect.ui(ui, &recent, &|a| tokens.token_for(a).map(String::from))
                    {
                        self.connect_to(&ctx, addr, true);
                    }
                });
            }
        }
    }

    /// Whether leaving now would lose edits the robot has not saved.
    pub fn has_unsaved_changes(&self) -> bool {
        self.robot().is_some_and(RobotScreen::has_unsaved_changes)
    }

    /// Asks to leave (disconnect, or close the window): at once if nothing is unsaved, else
    /// after the user confirms. Returns true if leaving now.
    pub fn request_leave(&mut self, ctx: &egui::Context, leave: Leave) -> bool {
        let now = match self.robot_mut() {
            Some(robot) => robot.request_leave(leave),
            None => Some(leave),
        };
        match now {
            Some(leave) => {
                self.do_leave(ctx, leave);
                true
            }
            None => false,
        }
    }

    fn do_leave(&mut self, ctx: &egui::Context, leave: Leave) {
        match leave {
            Leave::Disconnect => {
                self.screen = Screen::Connect;
                self.connect.connecting = false;
                self.connect.message = Some("Disconnected.".into());
            }
            Leave::CloseWindow => {
                self.allow_close = true;
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
        }
    }

    /// Whether the window may close without asking (set once the user confirmed).
    pub fn close_allowed(&self) -> bool {
        self.allow_close || !self.has_unsaved_changes()
    }
}
