//! The application: a list of robots (each its own connection and screen), the selected robot's
//! camera and tuning views or the field view of all of them, the connect screen to add one, and
//! the optional embedded server.

use std::net::SocketAddr;
use std::sync::Arc;

use egui::{Color32, RichText};
use omicam::config_edit::ConfigEditor;
use omicam::core::ConfigStore;
use omicam::net::EmbeddedServer;
use omicam_protocol::pb;

use crate::connection::Connection;
use crate::recent::RecentRobots;
use crate::robot::{Poll, RobotScreen};
use crate::views::{ConnectAction, ConnectView, FieldAction, FieldView, PALETTE, RobotOnField};

pub use crate::robot::{Leave, MainView, Tab};

/// One robot in the list.
pub struct RobotEntry {
    /// Its connection and views.
    pub screen: Box<RobotScreen>,
    /// Its colour in the list and on the field.
    pub colour: Color32,
    /// Why its connection ended, once it has (the entry stays, greyed, until removed).
    pub closed: Option<String>,
    remember: bool,
    /// The server the app runs for it (a demo or a replay), stopped when the entry goes.
    embedded: Option<(EmbeddedServer, DemoDir)>,
}

impl RobotEntry {
    /// Whether it is connected and welcomed.
    pub fn is_connected(&self) -> bool {
        self.closed.is_none() && self.screen.is_connected()
    }
}

/// Top-level app state, drawn by [`OmicontrolApp::draw`] (also used by tests without eframe).
pub struct OmicontrolApp {
    runtime: Arc<tokio::runtime::Runtime>,
    /// Connect screen state (kept across connections: the address typed, the last message).
    pub connect: ConnectView,
    robots: Vec<RobotEntry>,
    selected: usize,
    /// The connect screen is up to add a robot while others stay connected.
    pub adding: bool,
    /// What the middle of the window shows.
    pub main: MainView,
    /// The path typed to open a recording, and why the last one did not open.
    pub open_path: String,
    /// Why the last recording did not open.
    pub open_error: Option<String>,
    /// The open-a-recording window is up.
    pub opening: bool,
    /// Where demo robots record (default [`recordings_dir`]).
    pub recordings: Option<std::path::PathBuf>,
    /// The field view's state.
    pub field_view: FieldView,
    recent: RecentRobots,
    allow_close: bool,
    colours_used: usize,
    demos: usize,
}

/// Where the demo's recordings go: `$OMICONTROL_RECORDINGS_DIR`, else `omicontrol/recordings` in
/// the platform data directory.
pub fn recordings_dir() -> Option<std::path::PathBuf> {
    std::env::var_os("OMICONTROL_RECORDINGS_DIR")
        .map(std::path::PathBuf::from)
        .or_else(|| dirs::data_dir().map(|d| d.join("omicontrol").join("recordings")))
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
            robots: Vec::new(),
            selected: 0,
            adding: false,
            main: MainView::Camera,
            open_path: String::new(),
            open_error: None,
            opening: false,
            recordings: recordings_dir(),
            field_view: FieldView::default(),
            recent,
            allow_close: false,
            colours_used: 0,
            demos: 0,
        })
    }

    /// Starts an embedded omicam server on a loopback port with the synthetic camera, and
    /// connects to it: the one-command demo. The server edits a fresh copy of the shipped config
    /// in a temporary directory, so saving, reloading and venue profiles work as on a robot.
    pub fn start_demo(&mut self, ctx: &egui::Context) -> std::io::Result<SocketAddr> {
        self.start_demo_scene(ctx, None)
    }

    /// As [`OmicontrolApp::start_demo`], playing a built-in scene (e.g. `tape` to practise
    /// mirror calibration) or a scene file; `None` is `match-like`. Called again, it adds another
    /// demo robot (the field view shows them all).
    pub fn start_demo_scene(&mut self, ctx: &egui::Context, scene: Option<&str>) -> std::io::Result<SocketAddr> {
        let spec = omicam::source::SourceSpec::Synthetic(scene.map(String::from));
        let source = omicam::source::open(&spec, None).map_err(std::io::Error::other)?;
        let dir = DemoDir::create()?;
        let path = dir.0.join("omicam.toml");
        let mut editor = ConfigEditor::new(omicam::config::DEFAULT_CONFIG_TOML, Some(path.clone()))
            .map_err(std::io::Error::other)?;
        let name = match self.demos {
            0 => "demo (synthetic camera)".to_string(),
            n => format!("demo {} ({})", n + 1, scene.unwrap_or("match-like")),
        };
        let cfg = editor.set(&[("server.robot_name".into(), format!("{name:?}"))]).map_err(std::io::Error::other)?;
        editor.save().map_err(std::io::Error::other)?;
        let store = Arc::new(ConfigStore::with_editor(cfg, editor));
        let token = omicam::token::generate()?;
        let server = EmbeddedServer::start_with(store, source, SocketAddr::from(([127, 0, 0, 1], 0)), token.clone())?;
        let addr = server.addr();
        tracing::info!("demo server on {addr}, config {}", path.display());
        // The Record button works as on a robot; recordings outlive the demo's temporary files.
        if let Some(dir) = self.recordings.clone() {
            match std::fs::create_dir_all(&dir) {
                Ok(()) => server.core().recording.set_dir(dir),
                Err(e) => tracing::warn!("no recordings in the demo: cannot make {}: {e}", dir.display()),
            }
        }
        self.demos += 1;
        self.connect.set_address(&addr.to_string());
        self.connect_with_token(ctx, addr.to_string(), token, false);
        if let Some(e) = self.robots.last_mut() {
            e.embedded = Some((server, dir));
        }
        Ok(addr)
    }

    /// Opens a recording for review: an embedded replay server plays it through the pipeline
    /// (with the recorded config, paused on its first frame), so every view works on it as on a
    /// robot, and the timeline, plots and A/B run on the file. Remembered in the recent
    /// recordings.
    pub fn open_recording(&mut self, ctx: &egui::Context, path: &std::path::Path) -> Result<SocketAddr, String> {
        let recording = std::sync::Arc::new(omicam::record::Recording::open(path).map_err(|e| e.to_string())?);
        let first = recording.configs.first().ok_or_else(|| {
            format!("{}: holds no /omicam/config message (was it recorded by omicam?)", path.display())
        })?;
        let cfg = omicam::record::config_from_record(first)
            .map_err(|e| format!("{}: the recorded config does not load: {e}", path.display()))?;
        let source = omicam::source::ReplaySource::from_recording(recording.clone()).map_err(|e| e.to_string())?;
        let dir = DemoDir::create().map_err(|e| format!("cannot make a temporary directory: {e}"))?;
        let cfg_path = dir.0.join("omicam.toml");
        std::fs::write(&cfg_path, &first.toml).map_err(|e| format!("{}: {e}", cfg_path.display()))?;
        // The robot's venue profiles, so the Config tab loads them onto the replay as on the robot.
        let near = crate::replay::profiles_near(path);
        if !near.is_empty() && std::fs::create_dir_all(dir.0.join("profiles")).is_ok() {
            for (name, file) in near {
                if let Err(e) = std::fs::copy(&file, dir.0.join("profiles").join(format!("{name}.toml"))) {
                    tracing::warn!("venue profile {}: {e}", file.display());
                }
            }
        }
        let editor = ConfigEditor::new(&first.toml, Some(cfg_path)).map_err(|e| e.to_string())?;
        let store = Arc::new(ConfigStore::with_editor(cfg, editor));
        let token = omicam::token::generate().map_err(|e| format!("cannot make a token: {e}"))?;
        let server =
            EmbeddedServer::start_with(store, Box::new(source), SocketAddr::from(([127, 0, 0, 1], 0)), token.clone())
                .map_err(|e| format!("cannot start the replay server: {e}"))?;
        let addr = server.addr();
        tracing::info!("replaying {} on {addr}", path.display());
        self.connect_with_token(ctx, addr.to_string(), token, false);
        if let Some(e) = self.robots.last_mut() {
            e.embedded = Some((server, dir));
            e.screen.review = Some(Box::new(crate::replay::Review::new(path, recording)));
        }
        self.recent.remember_recording(path);
        self.main = MainView::Camera;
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

    /// Begins connecting with the robot's token (empty: watch only) and selects the new robot;
    /// the robots already connected stay connected.
    pub fn connect_with_token(&mut self, ctx: &egui::Context, addr: String, token: String, remember: bool) {
        self.connect.connecting = true;
        self.connect.message = None;
        let screen = self.start_screen(ctx, addr, token, remember);
        let colour = PALETTE[self.colours_used % PALETTE.len()];
        self.colours_used += 1;
        self.robots.push(RobotEntry { screen, colour, closed: None, remember, embedded: None });
        self.selected = self.robots.len() - 1;
        self.adding = false;
    }

    fn start_screen(&self, ctx: &egui::Context, addr: String, token: String, remember: bool) -> Box<RobotScreen> {
        let repaint_ctx = ctx.clone();
        let conn = Connection::start(self.runtime.handle(), addr, "omicontrol".into(), token.clone(), move || {
            repaint_ctx.request_repaint()
        });
        Box::new(RobotScreen::new(conn, token, remember))
    }

    /// Connects a robot whose connection ended again, in its place in the list.
    pub fn reconnect(&mut self, ctx: &egui::Context, index: usize) {
        let Some(e) = self.robots.get(index) else { return };
        let (addr, token, remember) =
            (e.screen.connection().addr().to_string(), e.screen.token().to_string(), e.remember);
        let screen = self.start_screen(ctx, addr, token, remember);
        if let Some(e) = self.robots.get_mut(index) {
            e.screen = screen;
            e.closed = None;
        }
    }

    /// Every robot in the list, in the order added.
    pub fn robots(&self) -> &[RobotEntry] {
        &self.robots
    }

    /// The selected robot's index.
    pub fn selected(&self) -> usize {
        self.selected
    }

    /// Selects a robot (its camera, tuning and evidence are shown).
    pub fn select(&mut self, index: usize) {
        if index < self.robots.len() && index != self.selected {
            self.selected = index;
            self.field_view.inspect = None;
        }
    }

    /// The selected robot's screen, while connecting or connected.
    pub fn robot(&self) -> Option<&RobotScreen> {
        self.robots.get(self.selected).filter(|e| e.closed.is_none()).map(|e| &*e.screen)
    }

    /// The selected robot's screen, mutably.
    pub fn robot_mut(&mut self) -> Option<&mut RobotScreen> {
        self.robots.get_mut(self.selected).filter(|e| e.closed.is_none()).map(|e| &mut *e.screen)
    }

    /// The selected robot's connection, if any.
    pub fn connection(&self) -> Option<&Connection> {
        self.robot().map(RobotScreen::connection)
    }

    /// Whether the selected robot is connected (its screen is up).
    pub fn is_connected(&self) -> bool {
        self.robots.get(self.selected).is_some_and(RobotEntry::is_connected)
    }

    /// Folds every robot's news in; handles connections that ended.
    fn poll(&mut self, ctx: &egui::Context) {
        let mut ended = Vec::new();
        for (i, e) in self.robots.iter_mut().enumerate() {
            if e.closed.is_some() {
                continue;
            }
            // The selected robot's pictures stay current on the field view too (its status bar).
            let shown = i == self.selected;
            if let Poll::Closed(addr, reason, was_connected) = e.screen.poll(ctx, &mut self.recent, shown) {
                ended.push((i, addr, reason, was_connected));
            }
            if let Some(map) = e.screen.take_heatmap() {
                self.field_view.set_heatmap(ctx, i, map);
            }
        }
        for (i, addr, reason, was_connected) in ended.into_iter().rev() {
            if was_connected {
                // Greyed in the list, at its last pose on the field, until removed or reconnected.
                self.robots[i].closed = Some(reason);
                if !self.is_connected() {
                    self.connect.message = Some(format!(
                        "Disconnected from {addr}: {}",
                        self.robots[i].closed.clone().unwrap_or_default()
                    ));
                }
            } else {
                self.remove(i);
                self.connect.message = Some(format!("Could not connect: {reason}"));
                self.connect.connecting = false;
                self.adding = true;
            }
        }
        if self.robots.iter().all(|e| e.closed.is_some()) && !self.robots.is_empty() {
            // Nothing left connected: back to the connect screen, as with one robot.
            self.robots.clear();
            self.connect.connecting = false;
            self.field_view.clear_heatmap();
        } else if self.robots.get(self.selected).is_some_and(|e| e.closed.is_some())
            && let Some(open) = self.robots.iter().position(|e| e.closed.is_none())
        {
            self.select(open);
        }
    }

    fn remove(&mut self, index: usize) {
        if index >= self.robots.len() {
            return;
        }
        self.robots.remove(index);
        // Indices shifted: the heatmap may now name another robot.
        self.field_view.clear_heatmap();
        self.field_view.inspect = None;
        if self.selected >= index && self.selected > 0 {
            self.selected -= 1;
        }
        if let Some(open) = self.robots.iter().position(|e| e.closed.is_none())
            && self.robots.get(self.selected).is_none_or(|e| e.closed.is_some())
        {
            self.selected = open;
        }
    }

    /// Draws the whole app into `ui`.
    pub fn draw(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        self.poll(&ctx);
        if !ctx.memory(|m| m.focused().is_some()) {
            let (f1, f2) = ctx.input_mut(|i| {
                (
                    i.consume_key(egui::Modifiers::NONE, egui::Key::F1),
                    i.consume_key(egui::Modifiers::NONE, egui::Key::F2),
                )
            });
            if f1 {
                self.main = MainView::Camera;
            }
            if f2 {
                self.main = MainView::Field;
            }
        }
        // A recording dropped on the window opens for review.
        let dropped: Vec<std::path::PathBuf> = ctx.input(|i| {
            i.raw.dropped_files.iter().map(|f| f.path().to_path_buf()).filter(|p| !p.as_os_str().is_empty()).collect()
        });
        for path in dropped {
            self.open_or_say(&ctx, &path);
        }
        self.open_window(&ctx);
        let connecting = self.robots.get(self.selected).is_some_and(|e| e.closed.is_none() && !e.screen.is_connected());
        if !self.robots.is_empty() {
            self.robots_panel(ui);
        }
        if self.robots.is_empty() || self.adding || connecting {
            let recent = self.recent.addresses.clone();
            let tokens = self.recent.clone();
            egui::CentralPanel::default().show(ui, |ui| {
                if self.adding
                    && self.robots.iter().any(RobotEntry::is_connected)
                    && ui.button("Back to the robots").clicked()
                {
                    self.adding = false;
                }
                if let Some(ConnectAction::Connect(addr)) =
                    self.connect.ui(ui, &recent, &|a| tokens.token_for(a).map(String::from))
                {
                    self.connect_to(&ctx, addr, true);
                }
                ui.add_space(16.0);
                ui.separator();
                if ui.button("Open a recording…").on_hover_text("Or drop an .mcap file on the window").clicked() {
                    self.opening = true;
                }
            });
            return;
        }
        self.connect.connecting = false;
        self.offer_targets();
        let mut main = self.main;
        let leave = self.robots.get_mut(self.selected).and_then(|e| e.screen.ui(ui, &mut main));
        self.main = main;
        self.send_b();
        if let Some(path) = self.robots.get_mut(self.selected).and_then(|e| e.screen.open_request.take()) {
            self.open_or_say(&ctx, &path);
        }
        if self.main == MainView::Field {
            self.field_ui(ui);
        }
        if let Some(leave) = leave {
            self.do_leave(&ctx, leave);
        }
    }

    /// Tells the selected robot's review which other robots take edits (where B can be sent).
    fn offer_targets(&mut self) {
        let targets: Vec<(usize, String)> = self
            .robots
            .iter()
            .enumerate()
            .filter(|(i, e)| *i != self.selected && e.is_connected() && e.screen.review.is_none())
            .filter(|(_, e)| e.screen.session.as_ref().is_some_and(|s| s.can_control))
            .map(|(i, e)| (i, e.screen.name()))
            .collect();
        if let Some(review) = self.robots.get_mut(self.selected).and_then(|e| e.screen.review.as_deref_mut()) {
            review.targets = targets;
        }
    }

    /// Puts B's calibration in force on the robot the review asked for.
    fn send_b(&mut self) {
        let Some(review) = self.robots.get_mut(self.selected).and_then(|e| e.screen.review.as_deref_mut()) else {
            return;
        };
        let Some((index, toml)) = review.send_b.take() else { return };
        let origin =
            format!("B from {}", review.path.file_name().map_or_else(String::new, |n| n.to_string_lossy().to_string()));
        let said = match self.robots.get_mut(index).and_then(|e| {
            let name = e.screen.name();
            e.screen.session.as_mut().map(|s| (name, s))
        }) {
            Some((name, session)) => {
                session.apply_sections(&toml, &origin);
                (
                    false,
                    format!("B's calibration sent to {name}: it runs there unsaved; save it on that robot to keep it"),
                )
            }
            None => (true, "that robot is gone".to_string()),
        };
        if let Some(review) = self.robots.get_mut(self.selected).and_then(|e| e.screen.review.as_deref_mut()) {
            review.message = Some(said);
        }
    }

    /// Opens a recording, or says why it did not open (in the open window).
    fn open_or_say(&mut self, ctx: &egui::Context, path: &std::path::Path) {
        match self.open_recording(ctx, path) {
            Ok(_) => {
                self.opening = false;
                self.open_error = None;
            }
            Err(e) => {
                self.opening = true;
                self.open_error = Some(e);
            }
        }
    }

    /// The window to open a recording: a path and the recent recordings.
    fn open_window(&mut self, ctx: &egui::Context) {
        if !self.opening {
            return;
        }
        let mut open = None;
        let mut keep = true;
        egui::Window::new("Open a recording").collapsible(false).open(&mut keep).show(ctx, |ui| {
            ui.horizontal(|ui| {
                let field = ui.add(
                    egui::TextEdit::singleline(&mut self.open_path).hint_text("path/to/game.mcap").desired_width(380.0),
                );
                let enter = field.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
                if ui.button("Open").clicked() || enter {
                    open = Some(std::path::PathBuf::from(self.open_path.trim()));
                }
            });
            if let Some(e) = &self.open_error {
                ui.label(RichText::new(e).color(Color32::from_rgb(255, 110, 90)));
            }
            if !self.recent.recordings.is_empty() {
                ui.label(RichText::new("Recent recordings").strong());
                for r in &self.recent.recordings {
                    if ui.link(r).clicked() {
                        open = Some(std::path::PathBuf::from(r));
                    }
                }
            }
        });
        if !keep {
            self.opening = false;
        }
        if let Some(path) = open {
            self.open_or_say(ctx, &path);
        }
    }

    /// The robot list: colour, name, status, frame rate and latency; select, add, remove.
    fn robots_panel(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        let mut select = None;
        let mut remove = None;
        let mut reconnect = None;
        egui::Panel::left("robots").default_size(190.0).show(ui, |ui| {
            ui.label(RichText::new("Robots").strong());
            for (i, e) in self.robots.iter().enumerate() {
                ui.separator();
                let latest = e.screen.track.latest();
                let (status, status_colour) = match (&e.closed, latest.map(|l| l.status())) {
                    (Some(_), _) => ("disconnected", Color32::GRAY),
                    (None, _) if !e.screen.is_connected() => ("connecting", Color32::GRAY),
                    (None, Some(pb::LocaliserStatus::Tracking)) => ("tracking", Color32::from_rgb(90, 220, 120)),
                    (None, Some(pb::LocaliserStatus::Relocalised)) => ("relocalised", Color32::from_rgb(255, 190, 60)),
                    (None, Some(pb::LocaliserStatus::Lost)) => ("lost", Color32::from_rgb(255, 90, 80)),
                    (None, _) => ("no localisation", Color32::GRAY),
                };
                ui.horizontal(|ui| {
                    let colour = if e.closed.is_some() { Color32::from_gray(90) } else { e.colour };
                    let (r, _) = ui.allocate_exact_size(egui::vec2(12.0, 12.0), egui::Sense::hover());
                    ui.painter().circle_filled(r.center(), 6.0, colour);
                    let full = e.screen.name();
                    // A long name (a recording's file) would widen the list past the views.
                    let short: String = if full.chars().count() > 26 {
                        full.chars().take(25).chain(std::iter::once('…')).collect()
                    } else {
                        full.clone()
                    };
                    let name = RichText::new(short);
                    let name = if e.closed.is_some() { name.color(Color32::GRAY) } else { name };
                    if ui.selectable_label(i == self.selected, name).on_hover_text(full).clicked() && e.closed.is_none()
                    {
                        select = Some(i);
                    }
                });
                ui.label(RichText::new(status).color(status_colour).small());
                match &e.closed {
                    Some(reason) => {
                        ui.label(RichText::new(reason).color(Color32::GRAY).small());
                        ui.horizontal(|ui| {
                            if ui.small_button("Reconnect").clicked() {
                                reconnect = Some(i);
                            }
                            if ui.small_button("Remove").clicked() {
                                remove = Some(i);
                            }
                        });
                    }
                    None if e.screen.is_connected() && e.screen.review.is_some() => {
                        ui.label(RichText::new("replaying a recording").small());
                    }
                    None if e.screen.is_connected() => {
                        let link = e.screen.connection().link_stats();
                        ui.label(
                            RichText::new(format!("{:.0} fps · {:.0} ms", link.fps, e.screen.camera.latency_ms()))
                                .small(),
                        )
                        .on_hover_text("Frames received per second · capture on the robot to decoded here");
                    }
                    None => {}
                }
            }
            ui.separator();
            if ui.button("Add robot…").clicked() {
                self.adding = true;
                self.connect.message = None;
            }
            if ui.button("Open recording…").on_hover_text("Or drop an .mcap file on the window").clicked() {
                self.opening = true;
            }
        });
        if let Some(i) = select {
            self.select(i);
        }
        if let Some(i) = reconnect {
            self.reconnect(&ctx, i);
        }
        if let Some(i) = remove {
            self.remove(i);
        }
    }

    /// The field view: controls and plots for the selected robot beside, every robot on it.
    fn field_ui(&mut self, ui: &mut egui::Ui) {
        let names: Vec<String> = self.robots.iter().map(|e| e.screen.name()).collect();
        let can: Vec<bool> = self.robots.iter().map(|e| e.screen.can_control()).collect();
        let on_field: Vec<RobotOnField<'_>> = self
            .robots
            .iter()
            .enumerate()
            .map(|(i, e)| RobotOnField {
                index: i,
                name: &names[i],
                colour: e.colour,
                connected: e.is_connected(),
                can_control: can[i],
                track: &e.screen.track,
            })
            .collect();
        let field = self
            .robots
            .get(self.selected)
            .and_then(|e| e.screen.field.as_ref())
            .or_else(|| self.robots.iter().find_map(|e| e.screen.field.as_ref()));
        let mut actions = Vec::new();
        let message = self.robots.get(self.selected).and_then(|e| e.screen.field_message.clone());
        let pending = self.robots.get(self.selected).is_some_and(|e| e.screen.heatmap_pending());
        egui::Panel::right("field controls").default_size(380.0).show(ui, |ui| {
            egui::ScrollArea::vertical().id_salt("field scroll").show(ui, |ui| {
                if let Some(a) = self.field_view.controls_ui(ui, on_field.get(self.selected)) {
                    actions.push(a);
                }
                if pending {
                    ui.label(RichText::new("asking the robot for its cost heatmap…").weak());
                }
                if let Some((error, text)) = &message {
                    let colour =
                        if *error { Color32::from_rgb(255, 110, 90) } else { Color32::from_rgb(140, 210, 140) };
                    ui.label(RichText::new(text).color(colour));
                }
            });
        });
        egui::CentralPanel::default().show(ui, |ui| {
            if let Some(a) = self.field_view.ui(ui, field, &on_field, self.selected) {
                actions.push(a);
            }
        });
        drop(on_field);
        for a in actions {
            self.field_action(a);
        }
    }

    fn field_action(&mut self, action: FieldAction) {
        match action {
            FieldAction::Place { robot, pose } => {
                if let Some(e) = self.robots.get_mut(robot) {
                    e.screen.place(pose);
                }
            }
            FieldAction::Relocalise => {
                if let Some(r) = self.robot_mut() {
                    r.relocalise();
                }
            }
            FieldAction::Heatmap => {
                if let Some(r) = self.robot_mut() {
                    r.request_heatmap();
                }
            }
            FieldAction::Select(i) => self.select(i),
        }
    }

    /// Whether leaving now would lose edits a robot has not saved.
    pub fn has_unsaved_changes(&self) -> bool {
        self.robots.iter().any(|e| e.closed.is_none() && e.screen.has_unsaved_changes())
    }

    /// Asks to leave (disconnect the selected robot, or close the window): at once if nothing
    /// is unsaved, else after the user confirms (on the robot with the unsaved edits). Returns
    /// true if leaving now.
    pub fn request_leave(&mut self, ctx: &egui::Context, leave: Leave) -> bool {
        if leave == Leave::CloseWindow
            && let Some(i) = self.robots.iter().position(|e| e.closed.is_none() && e.screen.has_unsaved_changes())
        {
            self.select(i);
            self.main = MainView::Camera;
        }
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
                self.remove(self.selected);
                if !self.robots.iter().any(|e| e.closed.is_none()) {
                    self.robots.clear();
                    self.connect.connecting = false;
                    self.connect.message = Some("Disconnected.".into());
                }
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
