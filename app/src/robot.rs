//! The robot screen: everything about one robot the app is connected (or connecting) to. It owns
//! the connection, the config session, the views and the sampling state, and is dropped on
//! disconnect, so nothing from an old connection (a request id, a half-done sample) survives
//! into the next.

use egui::{Color32, Pos2, RichText};
use omicam_protocol::pb::{self, envelope::Body};

use crate::connection::{Command, Connection, LinkStats, Status};
use crate::field_track::{FieldPose, FieldTrack, Roles};
use crate::recent::RecentRobots;
use crate::tuning::{Notice, Session, problems_text, sampling};
use crate::views::{CalibrationView, CameraView, ConfigView, PixelSource, Sample, ThresholdEditor};

/// One robot's screen: its connection and every view of it.
pub struct RobotScreen {
    connection: Connection,
    /// The config session, once the robot welcomed us with an editable config.
    pub session: Option<Session>,
    /// Camera view state.
    pub camera: CameraView,
    /// Threshold editor state.
    pub threshold: ThresholdEditor,
    /// Config view state.
    pub config_view: ConfigView,
    /// The Camera tab.
    pub camera_controls: crate::views::CameraControlsView,
    /// Mirror calibration view state.
    pub calibration: CalibrationView,
    /// The side panel's tab.
    pub tab: Tab,
    /// The robot's raw colour of a hovered pixel, `(pixel, colour)`.
    pub hover_raw: Option<([u32; 2], [u8; 3])>,
    /// The hovered pixel's request in flight.
    hover_request: Option<(u64, [u32; 2])>,
    token: String,
    remember: bool,
    welcomed: bool,
    stream: pb::StreamSettings,
    server_error: Option<String>,
    leave: Option<Leave>,
    leave_after_save: Option<Leave>,
    discard: Option<Discard>,
    /// Its localisation over time, for the field view.
    pub track: FieldTrack,
    /// The field its localiser runs on, once it said.
    pub field: Option<omicam::field::FieldModel>,
    /// The last answer about the field view's requests (placing, relocalising, the field).
    pub field_message: Option<(bool, String)>,
    /// The frame set Capture saves to, and what the last capture did (error?, text).
    pub frame_set: String,
    /// The last capture's outcome.
    pub capture_message: Option<(bool, String)>,
    /// The last check of the frame set (shown in its own window until closed).
    pub set_report: Option<Result<pb::FrameSetReport, String>>,
    /// The set report's thumbnails as textures, made when first drawn.
    set_thumbnails: Option<Vec<Option<egui::TextureHandle>>>,
    /// The first frame localised from the last placement or relocalisation the robot took.
    pub placed_at: Option<u64>,
    /// The recording under review, when this robot is the app's replay server.
    pub review: Option<Box<crate::replay::Review>>,
    /// A's view beside B's when reviewing: its maker, the view, and why the last frame failed.
    a_view: Option<(crate::replay::SideBySide, CameraView, Option<String>)>,
    /// The stream frame the last replay move landed on.
    pub replay_landed: Option<u64>,
    replay_wanted: Option<pb::replay_control::Op>,
    review_started: bool,
    /// The robot's name and whether it gave us control, from its Welcome (read every frame by
    /// the robot list and the field view, so not cloned from the connection each time).
    robot_name: String,
    control: bool,
    /// The last recording this robot finished (offered for review).
    pub last_recording: Option<std::path::PathBuf>,
    /// A recording the user asked to review (the app opens it).
    pub open_request: Option<std::path::PathBuf>,
    roles: Roles,
    field_requests: FieldRequests,
    heatmap_arrived: Option<pb::Costmap>,
    generation_seen: Option<u64>,
}

/// The field view's requests in flight, by tag. Their tags live apart from the session's (which
/// count up from 1), so a reply is never taken for the other's.
#[derive(Default)]
struct FieldRequests {
    next: u64,
    field: Option<u64>,
    heatmap: Option<u64>,
    place: Option<u64>,
    relocalise: Option<u64>,
    replay: Option<u64>,
    recording: Option<u64>,
    capture: Option<u64>,
    check_set: Option<u64>,
}

impl FieldRequests {
    const BASE: u64 = 1 << 48;

    fn tag(&mut self) -> u64 {
        self.next += 1;
        Self::BASE + self.next
    }
}

/// What happened to the connection since the last frame drawn.
pub enum Poll {
    /// Still connecting, or connected.
    Open,
    /// It ended: `(address, reason, whether it had been connected)`.
    Closed(String, String, bool),
}

impl RobotScreen {
    /// A screen for the robot at `addr` that `connection` is connecting to with `token`;
    /// `remember` adds the robot (and a token it accepts) to the recent robots once connected.
    pub fn new(connection: Connection, token: String, remember: bool) -> Self {
        Self {
            connection,
            session: None,
            camera: CameraView::new(),
            threshold: ThresholdEditor::default(),
            config_view: ConfigView::default(),
            camera_controls: Default::default(),
            calibration: CalibrationView::default(),
            tab: Tab::default(),
            hover_raw: None,
            hover_request: None,
            token,
            remember,
            welcomed: false,
            stream: pb::StreamSettings::default(),
            server_error: None,
            leave: None,
            leave_after_save: None,
            discard: None,
            track: FieldTrack::default(),
            field: None,
            field_message: None,
            frame_set: "venue".into(),
            capture_message: None,
            set_report: None,
            set_thumbnails: None,
            placed_at: None,
            review: None,
            a_view: None,
            replay_landed: None,
            replay_wanted: None,
            review_started: false,
            robot_name: String::new(),
            control: false,
            last_recording: None,
            open_request: None,
            roles: Roles::default(),
            field_requests: FieldRequests::default(),
            heatmap_arrived: None,
            generation_seen: None,
        }
    }

    /// The token this robot was connected with (empty: watch only).
    pub fn token(&self) -> &str {
        &self.token
    }

    /// The robot's name, as it introduced itself (its address until then).
    pub fn name(&self) -> String {
        if let Some(r) = &self.review {
            let file = r.path.file_name().map_or_else(String::new, |f| f.to_string_lossy().to_string());
            return format!("replay: {file}");
        }
        if self.robot_name.is_empty() { self.connection.addr().to_string() } else { self.robot_name.clone() }
    }

    /// Whether the robot accepted our token (changes are allowed).
    pub fn can_control(&self) -> bool {
        self.control
    }

    /// Sends a field-view request under a fresh tag; `None` if the link cannot take it.
    fn field_request(&mut self, body: Body) -> Option<u64> {
        let tag = self.field_requests.tag();
        self.connection.send(Command::Request(tag, Box::new(body))).then_some(tag)
    }

    /// Places the robot at `pose` (needs the token).
    pub fn place(&mut self, pose: FieldPose) {
        let pose = pb::Pose { x_cm: pose.x as f32, y_cm: pose.y as f32, heading_deg: pose.heading_deg as f32 };
        self.field_requests.place = self.field_request(Body::SetPose(pb::SetPose { pose: Some(pose) }));
    }

    /// Drops the pose; the next frame searches the whole field (needs the token).
    pub fn relocalise(&mut self) {
        self.field_requests.relocalise = self.field_request(Body::Relocalise(pb::Relocalise {}));
    }

    /// Moves the replay (seek, step, speed, looping); one move is in flight at a time, and a
    /// move asked for meanwhile waits (a newer seek replaces an older, steps add up).
    pub fn replay_control(&mut self, op: pb::replay_control::Op) {
        use pb::replay_control::Op;
        if self.field_requests.replay.is_some() {
            self.replay_wanted = Some(match (self.replay_wanted.take(), op) {
                (Some(Op::Step(a)), Op::Step(b)) => Op::Step(a.saturating_add(b)),
                (_, op) => op,
            });
            return;
        }
        let body = Body::ReplayControl(pb::ReplayControl { op: Some(op) });
        self.field_requests.replay = self.field_request(body);
    }

    /// Starts recording on the robot (every picture and all evidence), or stops the recording
    /// running; the robot names the file, in its recording directory.
    pub fn toggle_recording(&mut self) {
        let running = self.camera.server_stats().recording.as_ref().is_some_and(|r| r.active);
        let body = if running {
            Body::StopRecording(pb::StopRecording {})
        } else {
            Body::StartRecording(pb::StartRecording {
                images_hz: 0.0,
                evidence_hz: 0.0,
                frames_hz: 0.0,
                label: String::new(),
            })
        };
        self.field_requests.recording = self.field_request(body);
    }

    /// Whether the review stands paused on its first frame (or has moved on since): the
    /// opening seek, sent once the pause took hold, has landed.
    pub fn review_ready(&self) -> bool {
        self.review_started && !self.replay_busy()
    }

    /// Once the pause the review opens with took hold, goes to the first frame (frames played
    /// before the pause would otherwise be the one held).
    fn start_review(&mut self) {
        if self.review_started || self.review.is_none() {
            return;
        }
        if self.session.as_ref().is_some_and(|s| s.paused && s.held_frame.is_some() && s.settled()) {
            self.review_started = true;
            if let Some(first) = self.review.as_ref().and_then(|r| r.timeline.points.first()).map(|p| p.frame_number) {
                self.replay_control(pb::replay_control::Op::SeekFrame(first));
            }
        }
    }

    /// Whether a replay move is in flight or waiting.
    pub fn replay_busy(&self) -> bool {
        self.field_requests.replay.is_some() || self.replay_wanted.is_some()
    }

    /// Asks for the cost heatmap around the newest frame's pose (default window and step).
    pub fn request_heatmap(&mut self) {
        if self.field_requests.heatmap.is_none() {
            self.field_requests.heatmap = self.field_request(Body::GetCostmap(pb::GetCostmap::default()));
        }
    }

    /// Whether a heatmap was asked for and has not arrived.
    pub fn heatmap_pending(&self) -> bool {
        self.field_requests.heatmap.is_some()
    }

    /// A heatmap that arrived since the last call.
    pub fn take_heatmap(&mut self) -> Option<pb::Costmap> {
        self.heatmap_arrived.take()
    }

    /// Folds a frame into the field track, and asks for the field again when the config changed.
    fn track_frame(&mut self, f: &crate::connection::DecodedFrame) {
        if let Some(l) = &f.localisation {
            self.track.push(f.frame_number, f.capture_us, &f.detections, l, &self.roles);
        }
        if self.generation_seen != Some(f.config_generation) && self.field_requests.field.is_none() {
            self.generation_seen = Some(f.config_generation);
            self.field_requests.field = self.field_request(Body::GetField(pb::GetField {}));
            if let Some(s) = &self.session {
                self.roles = roles_of(s.config());
            }
        }
    }

    /// Takes the replies to the field view's requests; returns the rest.
    fn field_replies(&mut self, replies: Vec<crate::connection::Reply>) -> Vec<crate::connection::Reply> {
        let mut rest = Vec::new();
        for r in replies {
            let req = &mut self.field_requests;
            let refused = |e: &pb::Error| omicam::client::describe_error(e);
            if req.field == Some(r.tag) {
                req.field = None;
                match r.body {
                    Body::FieldReply(f) => match omicam::field::FieldModel::from_toml(&f.toml, "the robot's field") {
                        Ok(model) => self.field = Some(model),
                        Err(e) => self.field_message = Some((true, e.to_string())),
                    },
                    Body::Error(e) => {
                        self.field = None;
                        self.field_message = Some((true, refused(&e)));
                    }
                    _ => {}
                }
            } else if req.heatmap == Some(r.tag) {
                req.heatmap = None;
                match r.body {
                    Body::Costmap(m) => self.heatmap_arrived = Some(m),
                    Body::Error(e) => self.field_message = Some((true, format!("heatmap: {}", refused(&e)))),
                    _ => {}
                }
            } else if req.recording == Some(r.tag) {
                req.recording = None;
                self.field_message = Some(match r.body {
                    Body::RecordingReply(reply) => {
                        let st = reply.state.unwrap_or_default();
                        if st.active {
                            (false, format!("recording to {}", st.path))
                        } else {
                            self.last_recording = Some(st.path.clone().into());
                            (
                                !st.error.is_empty(),
                                format!(
                                    "recorded {} frames ({:.1} s, {:.1} MB) to {}{}",
                                    st.frames,
                                    st.duration_us as f64 / 1e6,
                                    st.bytes as f64 / 1e6,
                                    st.path,
                                    if st.error.is_empty() { String::new() } else { format!(": {}", st.error) }
                                ),
                            )
                        }
                    }
                    Body::Error(e) => (true, format!("recording: {}", refused(&e))),
                    _ => continue,
                });
            } else if req.capture == Some(r.tag) {
                req.capture = None;
                self.capture_message = Some(match r.body {
                    Body::CaptureReply(c) => {
                        (false, format!("frame {} saved: {} in the set", c.frame_number, c.frames_in_set))
                    }
                    Body::Error(e) => (true, refused(&e)),
                    _ => continue,
                });
            } else if req.check_set == Some(r.tag) {
                req.check_set = None;
                self.set_thumbnails = None;
                self.set_report = Some(match r.body {
                    Body::FrameSetReport(report) => Ok(report),
                    Body::Error(e) => Err(refused(&e)),
                    _ => continue,
                });
            } else if req.replay == Some(r.tag) {
                req.replay = None;
                match r.body {
                    Body::ReplayReply(reply) => self.replay_landed = Some(reply.effective_frame),
                    Body::Error(e) => {
                        if let Some(review) = &mut self.review {
                            review.message = Some((true, refused(&e)));
                        }
                    }
                    _ => {}
                }
                if let Some(op) = self.replay_wanted.take() {
                    self.replay_control(op);
                }
            } else if req.place == Some(r.tag) || req.relocalise == Some(r.tag) {
                let what = if req.place == Some(r.tag) { "placed" } else { "relocalising" };
                req.place = req.place.filter(|t| *t != r.tag);
                req.relocalise = req.relocalise.filter(|t| *t != r.tag);
                self.field_message = Some(match r.body {
                    Body::Ack(a) => {
                        self.placed_at = Some(a.effective_frame);
                        (false, format!("{what} from frame {}", a.effective_frame))
                    }
                    Body::Error(e) => (true, refused(&e)),
                    _ => continue,
                });
            } else {
                rest.push(r);
            }
        }
        rest
    }

    /// The connection.
    pub fn connection(&self) -> &Connection {
        &self.connection
    }

    /// Whether the robot has welcomed us (the camera view is up).
    pub fn is_connected(&self) -> bool {
        self.connection.status() == Status::Connected
    }

    /// Folds connection news into the views: the welcome, the newest frame, replies. Only the
    /// `shown` robot's camera view takes its pictures; every robot's frames feed its field track.
    pub fn poll(&mut self, ctx: &egui::Context, recent: &mut RecentRobots, shown: bool) -> Poll {
        match self.connection.status() {
            Status::Connecting => {}
            Status::Connected => {
                if !self.welcomed {
                    self.welcome(recent);
                }
                if let Some(f) = self.connection.take_frame() {
                    self.track_frame(&f);
                    if shown || self.camera.frame_number() == 0 {
                        self.camera.set_frame(ctx, f);
                        if let Some(s) = &mut self.session {
                            s.frame_shown(self.camera.frame_number());
                        }
                    }
                }
                let replies = self.field_replies(self.connection.take_replies());
                self.start_review();
                let rest = match &mut self.session {
                    Some(s) => s.handle(replies),
                    None => replies,
                };
                for r in rest {
                    if let Body::Error(e) = r.body {
                        self.server_error = Some(omicam::client::describe_error(&e));
                    }
                }
            }
            Status::Closed(reason) => return Poll::Closed(self.connection.addr().to_string(), reason, self.welcomed),
        }
        self.send_outbox();
        Poll::Open
    }

    /// Sends what the session queued; a request the link cannot take goes back to it.
    fn send_outbox(&mut self) {
        let Some(s) = &mut self.session else { return };
        for (tag, body) in s.take_outbox() {
            if !self.connection.send(Command::Request(tag, Box::new(body))) {
                s.not_sent(tag);
            }
        }
    }

    /// The robot accepted us: remember it, take its stream settings, open the config session.
    fn welcome(&mut self, recent: &mut RecentRobots) {
        self.welcomed = true;
        let conn = &self.connection;
        let welcome = conn.welcome().unwrap_or_default();
        self.robot_name.clone_from(&welcome.robot_name);
        self.control = welcome.capabilities.iter().any(|c| c == "control");
        if self.remember {
            recent.remember(conn.addr());
            // Only a token the robot accepted is worth remembering.
            if welcome.capabilities.iter().any(|c| c == "control") {
                recent.remember_token(conn.addr(), &self.token);
            }
        }
        self.stream = welcome.stream.clone().unwrap_or_default();
        match Session::new(&welcome) {
            Ok(mut s) => {
                s.refresh();
                s.list_profiles();
                // A review starts paused on the recording's first frame.
                if self.review.is_some() {
                    s.set_paused(true);
                }
                self.session = Some(s);
            }
            Err(e) => tracing::warn!("the robot's config cannot be edited here: {e}"),
        }
    }

    /// Whether leaving now would lose edits the robot has not saved.
    pub fn has_unsaved_changes(&self) -> bool {
        self.session.as_ref().is_some_and(|s| s.dirty || s.busy())
    }

    /// Asks to leave: returns the leave at once if nothing is unsaved, else asks first.
    pub fn request_leave(&mut self, leave: Leave) -> Option<Leave> {
        if self.has_unsaved_changes() {
            self.leave = Some(leave);
            None
        } else {
            Some(leave)
        }
    }

    /// Draws the robot screen; returns a leave the user confirmed. With `main` on the field, the
    /// toolbar and status bar are drawn and the app draws the field view (all robots) beside.
    pub fn ui(&mut self, ui: &mut egui::Ui, main: &mut MainView) -> Option<Leave> {
        let ctx = ui.ctx().clone();
        self.shortcuts(&ctx);
        let welcome = self.connection.welcome().unwrap_or_default();
        let (leave, discard) = self.toolbar(ui, &welcome, main);
        self.status_bar(ui, &welcome);
        self.timeline_panel(ui);
        if *main == MainView::Camera {
            self.side_panel(ui);
            self.image_panel(ui, &welcome);
        }
        if discard.is_some() {
            self.discard = discard;
        }
        self.discard_dialog(&ctx);
        self.set_report_window(&ctx);
        let now = if leave { self.request_leave(Leave::Disconnect) } else { None };
        let confirmed = now.or_else(|| self.leave_dialog(&ctx));
        if let Some(s) = &mut self.session {
            s.flush();
        }
        self.send_outbox();
        confirmed
    }

    /// Overlays, streamed masks, pause, undo and redo, save, reload, revert, disconnect;
    /// returns whether Disconnect was clicked and a discard to confirm.
    fn toolbar(&mut self, ui: &mut egui::Ui, welcome: &pb::Welcome, main: &mut MainView) -> (bool, Option<Discard>) {
        let conn = &self.connection;
        let mut leave = false;
        let mut discard = None;
        let mut stream_changed = false;
        let mut record_clicked = false;
        let mut capture_clicked = false;
        let mut check_clicked = false;
        egui::Panel::top("toolbar").show(ui, |ui| {
            ui.horizontal(|ui| {
                ui.label(RichText::new(&welcome.robot_name).strong());
                ui.separator();
                ui.selectable_value(main, MainView::Camera, "Camera").on_hover_text("This robot's camera (F1)");
                ui.selectable_value(main, MainView::Field, "Field").on_hover_text("Every robot on the field (F2)");
                ui.separator();
                ui.menu_button("Overlays", |ui| {
                    self.camera.overlays_ui(ui, &welcome.classes);
                    ui.separator();
                    ui.label(RichText::new("Streamed masks").strong());
                    for c in &welcome.classes {
                        let mut on = self.stream.mask_classes.contains(&c.id);
                        if ui.checkbox(&mut on, format!("stream {}", c.name)).changed() {
                            self.stream.mask_classes.retain(|id| *id != c.id);
                            if on {
                                self.stream.mask_classes.push(c.id);
                            }
                            stream_changed = true;
                        }
                    }
                    ui.separator();
                    let mut q = self.stream.jpeg_quality;
                    if ui.add(egui::Slider::new(&mut q, 10..=100).text("JPEG quality")).changed() {
                        self.stream.jpeg_quality = q;
                        stream_changed = true;
                    }
                });
                ui.separator();
                if let Some(s) = &mut self.session {
                    let paused = s.paused;
                    if ui
                        .add_enabled(s.can_control, egui::Button::new(if paused { "Resume" } else { "Pause" }))
                        .clicked()
                    {
                        s.set_paused(!paused);
                    }
                    ui.separator();
                    let undo = s.history.undo_label().map(|l| format!("Undo {l}"));
                    if ui
                        .add_enabled(undo.is_some() && s.can_control, egui::Button::new("Undo"))
                        .on_hover_text(undo.unwrap_or_else(|| "Nothing to undo".into()) + " (Ctrl+Z)")
                        .clicked()
                    {
                        s.undo();
                    }
                    let redo = s.history.redo_label().map(|l| format!("Redo {l}"));
                    if ui
                        .add_enabled(redo.is_some() && s.can_control, egui::Button::new("Redo"))
                        .on_hover_text(redo.unwrap_or_else(|| "Nothing to redo".into()) + " (Ctrl+Shift+Z)")
                        .clicked()
                    {
                        s.redo();
                    }
                    ui.separator();
                    let save = if s.dirty { "Save*" } else { "Save" };
                    if ui
                        .add_enabled(s.can_control, egui::Button::new(save))
                        .on_hover_text("Save on the robot (Ctrl+S)")
                        .clicked()
                    {
                        s.save();
                    }
                    if ui
                        .add_enabled(s.can_control, egui::Button::new("Reload"))
                        .on_hover_text("Reload the robot's file (Ctrl+R)")
                        .clicked()
                    {
                        discard = Some(Discard::Reload);
                    }
                    if ui
                        .add_enabled(s.can_control && s.dirty, egui::Button::new("Revert"))
                        .on_hover_text("Drop unsaved changes")
                        .clicked()
                    {
                        discard = Some(Discard::Revert);
                    }
                    ui.separator();
                }
                if self.review.is_none() && welcome.capabilities.iter().any(|c| c == "control") {
                    let rec = self.camera.server_stats().recording.clone().filter(|r| r.active);
                    let label = match &rec {
                        Some(r) => format!(
                            "Stop recording ({:.0} s, {:.0} MB)",
                            r.duration_us as f64 / 1e6,
                            r.bytes as f64 / 1e6
                        ),
                        None => "Record".to_string(),
                    };
                    if ui
                        .button(label)
                        .on_hover_text("Record this robot to an MCAP file in its recording directory")
                        .clicked()
                    {
                        record_clicked = true;
                    }
                    ui.add(egui::TextEdit::singleline(&mut self.frame_set).desired_width(70.0))
                        .on_hover_text("The frame set Capture saves to (framesets/NAME/ on the robot)");
                    if ui
                        .button("Capture")
                        .on_hover_text(
                            "Save this camera frame, as the camera gave it, to the frame set on the robot: \
                             tune against frames from several places and lights, play the set with --source dir:",
                        )
                        .clicked()
                    {
                        capture_clicked = true;
                    }
                    if ui
                        .button("Check set")
                        .on_hover_text("Run the classes as edited now on every frame of the set")
                        .clicked()
                    {
                        check_clicked = true;
                    }
                    if let Some((err, text)) = &self.capture_message {
                        let colour = if *err { Color32::from_rgb(255, 110, 90) } else { Color32::from_gray(180) };
                        ui.label(RichText::new(text).color(colour).small());
                    }
                    if rec.is_none()
                        && let Some(path) = &self.last_recording
                        && ui.button("Review it").on_hover_text(path.display().to_string()).clicked()
                    {
                        self.open_request = Some(path.clone());
                    }
                    ui.separator();
                }
                if ui.button("Disconnect").clicked() {
                    leave = true;
                }
            });
        });
        if stream_changed {
            conn.send(Command::SetStream(self.stream.clone()));
        }
        if record_clicked {
            self.toggle_recording();
        }
        if capture_clicked {
            let set = self.frame_set.trim().to_string();
            self.field_requests.capture = self.field_request(Body::CaptureFrame(pb::CaptureFrame { set }));
        }
        if check_clicked {
            let set = self.frame_set.trim().to_string();
            self.field_requests.check_set = self.field_request(Body::CheckFrameSet(pb::CheckFrameSet { set }));
        }
        (leave, discard)
    }

    /// The replay's timeline, plots and A/B along the bottom, when reviewing a recording.
    fn timeline_panel(&mut self, ui: &mut egui::Ui) {
        let Some(review) = self.review.as_deref_mut() else { return };
        let paused = self.session.as_ref().is_some_and(|s| s.paused);
        let can_control = self.session.as_ref().is_some_and(|s| s.can_control);
        let at = crate::views::replay_at(self.camera.server_stats().replay.as_ref(), paused, can_control);
        let mut actions = Vec::new();
        egui::Panel::bottom("timeline").resizable(true).default_size(400.0).show(ui, |ui| {
            egui::ScrollArea::vertical().id_salt("timeline scroll").show(ui, |ui| {
                actions = crate::views::timeline_ui(ui, review, at);
            });
        });
        let focused = ui.ctx().memory(|m| m.focused().is_some());
        if !focused && can_control {
            let keys = ui.ctx().input_mut(|i| {
                [
                    i.consume_key(egui::Modifiers::NONE, egui::Key::Space),
                    i.consume_key(egui::Modifiers::NONE, egui::Key::ArrowLeft),
                    i.consume_key(egui::Modifiers::NONE, egui::Key::ArrowRight),
                    i.consume_key(egui::Modifiers::NONE, egui::Key::PageUp),
                    i.consume_key(egui::Modifiers::NONE, egui::Key::PageDown),
                    i.consume_key(egui::Modifiers::NONE, egui::Key::I),
                    i.consume_key(egui::Modifiers::NONE, egui::Key::O),
                ]
            });
            if keys[5] {
                review.range.0 = Some(at.frame);
            }
            if keys[6] {
                review.range.1 = Some(at.frame);
            }
            if keys[0] {
                actions.push(crate::views::ReplayAction::Paused(!paused));
            }
            if keys[1] {
                actions.push(crate::views::ReplayAction::Step(-1));
            }
            if keys[2] {
                actions.push(crate::views::ReplayAction::Step(1));
            }
            for (pressed, forward) in [(keys[3], false), (keys[4], true)] {
                if pressed && let Some(n) = review.next_stop(at.frame, forward) {
                    actions.push(crate::views::ReplayAction::Seek(n));
                }
            }
        }
        for a in actions {
            self.replay_action(a);
        }
    }

    /// Carries out a timeline action.
    pub fn replay_action(&mut self, action: crate::views::ReplayAction) {
        use crate::views::ReplayAction as A;
        use pb::replay_control::Op;
        match action {
            A::Seek(n) => self.replay_control(Op::SeekFrame(n)),
            A::Step(k) => self.replay_control(Op::Step(k)),
            A::Speed(s) => self.replay_control(Op::Speed(s)),
            A::Looping(l) => self.replay_control(Op::Looping(l)),
            A::Paused(p) => {
                if let Some(s) = &mut self.session {
                    s.set_paused(p);
                }
            }
            A::AbEdited => {
                let text = self.session.as_ref().map(|s| s.text());
                if let (Some(review), Some(text)) = (self.review.as_deref_mut(), text) {
                    review.ab =
                        Some(crate::replay::AbRun::start(review.recording.clone(), text, "the edited config".into()));
                }
            }
            A::AbFile(path) => {
                let frame = self.camera.server_stats().replay.map_or(0, |r| r.recorded_frame);
                let Some(review) = self.review.as_deref_mut() else { return };
                let name =
                    std::path::Path::new(&path).file_name().map_or(path.clone(), |n| n.to_string_lossy().to_string());
                match std::fs::read_to_string(&path)
                    .map_err(|e| format!("{path}: {e}"))
                    .and_then(|t| review.b_from(&t, &path, frame))
                {
                    Ok(text) => review.ab = Some(crate::replay::AbRun::start(review.recording.clone(), text, name)),
                    Err(e) => review.message = Some((true, e)),
                }
            }
            A::SaveBProfile(name) => {
                let Some(review) = self.review.as_deref_mut() else { return };
                let Some(toml) = review.ab.as_ref().and_then(|a| a.result()).map(|r| r.config_toml.clone()) else {
                    review.message = Some((true, "re-run with a B first".into()));
                    return;
                };
                let dir = review.profiles_dir();
                let saved = omicam::config_edit::ConfigEditor::new(&toml, None)
                    .and_then(|e| omicam::profiles::write(&dir, &name, &e))
                    .map_err(|e| e.to_string());
                review.message = Some(match saved {
                    Ok(path) => (false, format!("B saved as profile `{name}`: {}", path.display())),
                    Err(e) => (true, format!("cannot save B as profile `{name}`: {e}")),
                });
                review.refresh_profiles();
            }
            A::SendB(index) => {
                let Some(review) = self.review.as_deref_mut() else { return };
                let Some(toml) = review.ab.as_ref().and_then(|a| a.result()).map(|r| r.config_toml.clone()) else {
                    review.message = Some((true, "re-run with a B first".into()));
                    return;
                };
                match omicam::config_edit::ConfigEditor::new(&toml, None) {
                    Ok(e) => review.send_b = Some((index, e.sections(&omicam::profiles::SECTIONS))),
                    Err(e) => review.message = Some((true, format!("B does not load: {e}"))),
                }
            }
            A::Cut(path) => {
                let Some(review) = self.review.as_deref_mut() else { return };
                review.message = Some(match review.cut(std::path::Path::new(&path)) {
                    Ok(said) => (false, said),
                    Err(e) => (true, e),
                });
            }
            A::SaveB(path) => {
                let Some(review) = self.review.as_deref_mut() else { return };
                let Some(toml) = review.ab.as_ref().and_then(|a| a.result()).map(|r| r.config_toml.clone()) else {
                    return;
                };
                review.message = Some(match omicam::atomic_file::write(std::path::Path::new(&path), toml.as_bytes()) {
                    Ok(()) => (false, format!("B saved to {path}")),
                    Err(e) => (true, format!("cannot save B to {path}: {e}")),
                });
            }
            A::ExportCsv(path, from, to) => {
                let Some(review) = self.review.as_deref_mut() else { return };
                review.message = Some(match review.export_csv(std::path::Path::new(&path), from, to) {
                    Ok(rows) => (false, format!("{rows} frames written to {path}")),
                    Err(e) => (true, format!("cannot write {path}: {e}")),
                });
            }
            A::SavePng(path) => {
                let classes = self.connection.welcome().unwrap_or_default().classes;
                let Some(review) = self.review.as_deref_mut() else { return };
                review.message = Some(match self.camera.composite(&classes) {
                    None => (true, "no frame on screen yet".into()),
                    Some(img) => match save_png(std::path::Path::new(&path), &img) {
                        Ok(()) => (false, format!("frame saved to {path}")),
                        Err(e) => (true, format!("cannot save {path}: {e}")),
                    },
                });
            }
            A::ExportRrd(path) => {
                if let Some(review) = self.review.as_deref_mut() {
                    review.export_rrd(std::path::Path::new(&path));
                }
            }
            A::OpenInRerun => {
                let Some(review) = self.review.as_deref_mut() else { return };
                review.message = Some(open_in_rerun(&review.path));
            }
        }
    }

    /// Robot, link and edit figures along the bottom.
    fn status_bar(&self, ui: &mut egui::Ui, welcome: &pb::Welcome) {
        let conn = &self.connection;
        let link: LinkStats = conn.link_stats();
        egui::Panel::bottom("status").show(ui, |ui| {
            let stats = self.camera.server_stats();
            ui.horizontal(|ui| {
                ui.label(RichText::new(&welcome.robot_name).strong());
                let role = if welcome.capabilities.iter().any(|c| c == "control") { "control" } else { "watch only" };
                ui.label(format!("{} · {role} · omicam {}", conn.addr(), welcome.server_version));
                ui.separator();
                ui.label(format!("frame {}", self.camera.frame_number()));
                if let Some(held) = self.session.as_ref().and_then(|s| s.held_frame) {
                    ui.label(RichText::new(format!("paused on frame {held}")).strong())
                        .on_hover_text("The robot holds this frame: edits re-process it and sampling reads its pixels");
                }
                ui.separator();
                ui.label(format!("camera {:.1} fps", stats.fps));
                ui.label(format!("received {:.1} fps", link.fps));
                ui.separator();
                ui.label(format!("{:.0} kB/s", link.bytes_per_s / 1000.0));
                ui.separator();
                if let Some(r) = self.camera.server_stats().replay.filter(|_| self.review.is_some()) {
                    // A recorded frame's capture time is the game's, not now: latency means nothing.
                    ui.label(RichText::new(format!("recorded frame {}", r.recorded_frame)).strong());
                } else {
                    ui.label(format!("latency {:.1} ms", self.camera.latency_ms())).on_hover_text(
                        "Capture on the robot to decoded here, with the robot's clock estimated by Ping/Pong",
                    );
                }
                if let Some(rtt) = link.rtt_ms {
                    ui.label(format!("rtt {rtt:.1} ms"));
                }
                if let Some(d) = self.session.as_ref().and_then(|s| s.edit_delay) {
                    ui.separator();
                    let ms = d.ms.map_or(String::new(), |ms| format!(", {ms:.0} ms"));
                    ui.label(format!("edit -> frame +{}{ms}", d.frames)).on_hover_text(
                        "Frames between the edit arriving and the first frame using it; time until it was on screen",
                    );
                }
                if stats.cpu_temp_c.is_finite() && stats.cpu_temp_c > 0.0 {
                    ui.separator();
                    ui.label(format!("CPU {:.0} °C", stats.cpu_temp_c));
                }
                if stats.dropped_frames > 0 {
                    ui.separator();
                    ui.label(format!("{} dropped", stats.dropped_frames));
                }
                if let Some(l) = &stats.link {
                    ui.separator();
                    controller_link_label(ui, l);
                }
                if let Some(c) = self.track.latest().and_then(|e| e.localisation.mirror_correction.as_ref()) {
                    ui.separator();
                    mirror_correction_label(ui, c);
                }
                if let Some(c) = stats.camera.as_ref().filter(|c| c.auto_exposure || c.exposure != 1.0 || c.gain != 1.0)
                {
                    ui.separator();
                    let auto = if c.auto_exposure { " auto" } else { "" };
                    ui.label(format!("exposure {:.2}{auto}", c.exposure)).on_hover_text(format!(
                        "floor luma {:.0} (target {:.0}), gain {:.1}{}{}",
                        c.mean_y,
                        c.target_y,
                        c.gain,
                        if c.saturated { ", at its limit" } else { "" },
                        if c.error.is_empty() { String::new() } else { format!("\n{}", c.error) }
                    ));
                }
                if self.session.as_ref().is_some_and(|s| s.dirty) {
                    ui.separator();
                    ui.label(RichText::new("unsaved changes").color(Color32::from_rgb(255, 190, 60)));
                }
                let (events, alert) = conn.events();
                if let Some(a) = alert {
                    ui.separator();
                    let text = format!("{}: {}", a.kind.replace('_', " "), a.message);
                    let recent: Vec<String> =
                        events.iter().map(|e| format!("frame {}: {} {}", e.frame_number, e.kind, e.message)).collect();
                    ui.label(RichText::new(text).color(Color32::from_rgb(255, 110, 90)))
                        .on_hover_text(format!("The robot's last events:\n{}", recent.join("\n")));
                }
            });
        });
    }

    /// The last frame-set check: per frame, whether the ball and goals were found and each
    /// class's pixels, so a threshold that works here but fails at the other end of the field
    /// shows.
    fn set_report_window(&mut self, ctx: &egui::Context) {
        let Some(report) = &self.set_report else { return };
        if let (Ok(r), None) = (report, &self.set_thumbnails) {
            let textures = r
                .frames
                .iter()
                .map(|f| {
                    let img = omicam::jpeg::default_codec().decode(&f.thumbnail).ok()?;
                    let size = [img.width as usize, img.height as usize];
                    let colour = egui::ColorImage::from_rgb(size, &img.data);
                    Some(ctx.load_texture(format!("set-{}", f.file), colour, egui::TextureOptions::LINEAR))
                })
                .collect();
            self.set_thumbnails = Some(textures);
        }
        let mut open = true;
        let mut show: Option<String> = None;
        let can_show = self.session.as_ref().is_some_and(|s| s.can_control);
        let thumbnails = self.set_thumbnails.as_deref().unwrap_or(&[]);
        egui::Window::new(format!("Frame set {}", self.frame_set)).open(&mut open).show(ctx, |ui| match report {
            Err(e) => {
                ui.label(RichText::new(e).color(Color32::from_rgb(255, 110, 90)));
            }
            Ok(r) => {
                let all = r.frames.iter().filter(|f| f.ball && f.yellow_goal && f.blue_goal).count();
                ui.label(format!("{} frames; ball and both goals found in {all}", r.frames.len()));
                ui.label(
                    RichText::new(
                        "Click a frame to pause the robot on it: sample, fit and edit on it, then Check set again",
                    )
                    .weak()
                    .small(),
                );
                let mark = |b: bool| if b { "yes" } else { "NO" };
                let bad = Color32::from_rgb(255, 110, 90);
                egui::ScrollArea::horizontal().id_salt("set strip").show(ui, |ui| {
                    ui.horizontal(|ui| {
                        for (k, f) in r.frames.iter().enumerate() {
                            ui.vertical(|ui| {
                                let clicked = match thumbnails.get(k).and_then(Option::as_ref) {
                                    Some(t) => ui
                                        .add_enabled(
                                            can_show,
                                            egui::Button::image(egui::Image::new(t).max_width(160.0)),
                                        )
                                        .on_hover_text(format!("Show {} on the robot", f.file))
                                        .clicked(),
                                    None => ui.add_enabled(can_show, egui::Button::new(&f.file)).clicked(),
                                };
                                if clicked {
                                    show = Some(f.file.clone());
                                }
                                ui.label(RichText::new(&f.file).small());
                                let all_found = f.ball && f.yellow_goal && f.blue_goal;
                                let text = format!(
                                    "ball {} · yellow {} · blue {}",
                                    mark(f.ball),
                                    mark(f.yellow_goal),
                                    mark(f.blue_goal)
                                );
                                ui.label(if all_found {
                                    RichText::new(text).small()
                                } else {
                                    RichText::new(text).small().color(bad)
                                });
                            });
                        }
                    });
                });
                ui.separator();
                egui::Grid::new("set report").striped(true).show(ui, |ui| {
                    ui.strong("frame");
                    ui.strong("ball");
                    ui.strong("yellow");
                    ui.strong("blue");
                    ui.strong("pixels");
                    ui.end_row();
                    for f in &r.frames {
                        ui.label(&f.file);
                        ui.label(mark(f.ball));
                        ui.label(mark(f.yellow_goal));
                        ui.label(mark(f.blue_goal));
                        let counts: Vec<String> =
                            f.classes.iter().map(|c| format!("{} {}", c.class, c.pixels)).collect();
                        ui.label(counts.join(", "));
                        ui.end_row();
                    }
                });
            }
        });
        if let (Some(file), Some(s)) = (show, self.session.as_mut()) {
            s.show_set_frame(self.frame_set.trim(), &file);
        }
        if !open {
            self.set_thumbnails = None;
            self.set_report = None;
        }
    }

    /// The tuning tabs: thresholds, mirror calibration, config.
    fn side_panel(&mut self, ui: &mut egui::Ui) {
        if let Some(s) = &mut self.session {
            egui::Panel::right("tuning").default_size(400.0).show(ui, |ui| {
                ui.horizontal(|ui| {
                    ui.selectable_value(&mut self.tab, Tab::Thresholds, "Thresholds");
                    ui.selectable_value(&mut self.tab, Tab::Calibration, "Mirror");
                    ui.selectable_value(&mut self.tab, Tab::Camera, "Camera settings");
                    ui.selectable_value(&mut self.tab, Tab::Config, "Config");
                });
                if !s.can_control {
                    ui.label(
                        RichText::new("Watch only: reconnect with the robot's token to change it.")
                            .color(Color32::from_rgb(255, 190, 60)),
                    );
                }
                notice_ui(ui, s.notice.as_ref());
                if let Some(e) = &self.server_error {
                    ui.label(RichText::new(e).color(Color32::from_rgb(255, 110, 90)));
                }
                ui.separator();
                egui::ScrollArea::vertical().id_salt("tuning scroll").show(ui, |ui| match self.tab {
                    Tab::Thresholds => {
                        self.threshold.ui(ui, s);
                        ui.separator();
                        hover_ui(ui, self.camera.hovered, self.hover_raw);
                        ui.label(
                            RichText::new(
                                "Shift-click: add colour · Alt-click: remove colour · drag: fit a box · \
                                 right-drag: pan · scroll: zoom · double-click: fit",
                            )
                            .weak()
                            .small(),
                        );
                    }
                    Tab::Calibration => {
                        let pixels = self.camera.pixels();
                        let scale = f64::from(self.camera.scale().max(1e-3));
                        self.calibration.ui(ui, s, &pixels, scale, self.camera.frame_number());
                    }
                    Tab::Camera => {
                        let state = self.camera.server_stats().camera.clone();
                        self.camera_controls.ui(ui, s, state.as_ref());
                    }
                    Tab::Config => self.config_view.ui(ui, s),
                });
            });
        }
    }

    /// The camera image with its overlays, and what the pointer does on it.
    fn image_panel(&mut self, ui: &mut egui::Ui, welcome: &pb::Welcome) {
        let robot_mask = self.session.as_ref().map(|s| s.config().vision.robot_mask_radius_px as f32);
        self.camera.calibrating = self.tab == Tab::Calibration;
        self.camera.keep_masks = self.review.is_some();
        // Reviewing: the recorded detections (A) of the frame on screen, dashed under the live run.
        self.camera.reference = match (&self.review, self.camera.server_stats().replay) {
            (Some(r), Some(at)) => {
                let i = r.recording.position_of_frame(at.recorded_frame);
                r.recording
                    .frames
                    .get(i)
                    .filter(|f| f.frame_number == at.recorded_frame)
                    .and_then(|f| f.frame.as_ref())
                    .map_or_else(Vec::new, |f| f.detections.clone())
            }
            _ => Vec::new(),
        };
        let beside = self.review.as_ref().is_some_and(|r| r.beside);
        if beside {
            self.update_a_view(ui.ctx(), welcome);
        } else {
            self.a_view = None;
        }
        egui::CentralPanel::default().show(ui, |ui| {
            let sample = match self.a_view.as_mut() {
                Some((_, a, said)) => {
                    let camera = &mut self.camera;
                    let mut sample = None;
                    ui.columns(2, |cols| {
                        cols[0].label(RichText::new("A: as the robot saw it (recorded config)").strong());
                        if let Some(e) = said {
                            cols[0].label(RichText::new(e.as_str()).color(Color32::from_rgb(255, 110, 90)));
                        }
                        a.ui(&mut cols[0], &welcome.classes, robot_mask);
                        cols[1].label(RichText::new("B: the live re-run (running config)").strong());
                        sample = camera.ui(&mut cols[1], &welcome.classes, robot_mask);
                    });
                    sample
                }
                None => self.camera.ui(ui, &welcome.classes, robot_mask),
            };
            let scale = f64::from(self.camera.scale().max(1e-3));
            // Sample the frame on screen, not whatever the robot processed since.
            let shown = self.camera.frame_number();
            if let Some(sample) = sample {
                self.on_sample(sample, scale, shown);
            }
            self.sample_hovered_pixel(scale, shown);
            self.apply_arrived_samples();
            if self.tab == Tab::Calibration
                && let Some(s) = &self.session
            {
                let painter = ui.painter().clone();
                let cam = &self.camera;
                let k = cam.crop_to_screen([0.0, 0.0]).map_or(1.0, |(_, k)| k);
                let to_screen = |p: [f64; 2]| cam.crop_to_screen(p).map_or(Pos2::ZERO, |(q, _)| q);
                self.calibration.draw_overlay(&painter, s, &to_screen, k);
            }
        });
    }

    /// A's view beside B's, when reviewing with "A beside B" on.
    pub fn a_view(&self) -> Option<&CameraView> {
        self.a_view.as_ref().map(|(_, v, _)| v)
    }

    /// Keeps A's view (beside B's) on the recorded frame on screen, with B's overlays.
    fn update_a_view(&mut self, ctx: &egui::Context, welcome: &pb::Welcome) {
        let Some(review) = self.review.as_deref() else { return };
        let (side, a, said) = self.a_view.get_or_insert_with(|| {
            let repaint = ctx.clone();
            let side = crate::replay::SideBySide::start(
                review.recording.clone(),
                crate::connection::class_colours(welcome),
                move || repaint.request_repaint(),
            );
            let mut view = CameraView::new();
            view.keep_masks = true;
            (side, view, None)
        });
        let frame = self.camera.server_stats().replay.map(|r| r.recorded_frame).filter(|&n| n > 0);
        if let Some(n) = frame {
            let masks: Vec<u32> = self.camera.mask_styles.keys().copied().collect();
            side.ask(n, &masks);
        }
        match side.take() {
            Some(Ok(d)) => {
                a.set_frame(ctx, d);
                *said = None;
            }
            Some(Err(e)) => *said = Some(e),
            None => {}
        }
        a.show_frame = self.camera.show_frame;
        a.show_masks = self.camera.show_masks;
        a.show_detections = self.camera.show_detections;
        for (id, style) in &self.camera.mask_styles {
            a.mask_styles.insert(*id, *style);
        }
    }

    /// Acts on a click or drag on the image: a calibration mark, the mirror centre, or a colour
    /// sample (the robot's own pixels of frame `shown`, asked for and applied when they arrive).
    fn on_sample(&mut self, sample: Sample, scale: f64, shown: u64) {
        let Some(s) = &mut self.session else { return };
        match sample {
            Sample::Click(at) => {
                let pixels = self.camera.pixels();
                self.calibration.click(s, [at[0] / scale, at[1] / scale], &pixels, scale);
            }
            Sample::MoveCentre(at, done) => {
                let c = [at[0] / scale, at[1] / scale];
                if done {
                    self.calibration.dragged_centre = None;
                    let edit = vec![("vision.mirror_centre_px".to_string(), format!("[{:.1}, {:.1}]", c[0], c[1]))];
                    if let Err(p) = s.edit("move mirror centre", edit, None) {
                        self.calibration.message = Some((true, problems_text(&p, "; ")));
                    }
                } else {
                    self.calibration.dragged_centre = Some(c);
                }
            }
            other => {
                // The robot's own pixels, not the JPEG's: ask, and apply when they arrive.
                let tag = ThresholdEditor::rect_of(&other, scale).map(|rect| s.request_pixels(rect, shown));
                match tag {
                    Some(tag) => self.threshold.waiting.push((tag, other)),
                    None => {
                        let pixels = self.camera.pixels();
                        self.threshold.apply_sample(s, &other, &pixels, shown);
                    }
                }
            }
        }
    }

    /// Asks for the hovered pixel's raw colour, one request at a time.
    fn sample_hovered_pixel(&mut self, scale: f64, shown: u64) {
        let Some(s) = &mut self.session else { return };
        // The hovered pixel's raw colour, one request at a time.
        if let Some((tag, px)) = self.hover_request
            && let Some(reply) = s.take_pixels(tag)
        {
            self.hover_request = None;
            if let Ok(p) = reply
                && p.rgb.len() >= 3
            {
                self.hover_raw = Some((px, [p.rgb[0], p.rgb[1], p.rgb[2]]));
            }
        }
        if let Some((px, _)) = self.camera.hovered
            && self.hover_request.is_none()
            && self.hover_raw.is_none_or(|(p, _)| p != px)
            && let Some(rect) = ThresholdEditor::rect_of(&Sample::Add(px), scale)
        {
            self.hover_request = Some((s.request_pixels(rect, shown), px));
        }
    }

    /// Applies sampled colours in click order, each as its pixels arrive.
    fn apply_arrived_samples(&mut self) {
        let Some(s) = &mut self.session else { return };
        // Apply sampled colours in click order, each as its pixels arrive.
        while let Some((tag, sample)) = self.threshold.waiting.first().cloned() {
            let Some(reply) = s.take_pixels(tag) else { break };
            self.threshold.waiting.remove(0);
            match reply {
                Ok(p) => {
                    let colours: Vec<[u8; 3]> = p.rgb.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
                    let source = PixelSource { frame_number: p.frame_number, raw: true };
                    self.threshold.apply_colours(s, &sample, &colours, source);
                }
                Err(e) => {
                    tracing::warn!("no raw pixels from the robot ({e}); sampling the JPEG");
                    let pixels = self.camera.pixels();
                    self.threshold.apply_sample(s, &sample, &pixels, self.camera.frame_number());
                }
            }
        }
    }

    fn shortcuts(&mut self, ctx: &egui::Context) {
        // In a text field Ctrl+Z belongs to the text.
        if ctx.memory(|m| m.focused().is_some()) {
            return;
        }
        let (undo, redo, save, reload) = ctx.input_mut(|i| {
            let redo = i.consume_key(egui::Modifiers::COMMAND | egui::Modifiers::SHIFT, egui::Key::Z)
                || i.consume_key(egui::Modifiers::COMMAND, egui::Key::Y);
            (
                i.consume_key(egui::Modifiers::COMMAND, egui::Key::Z),
                redo,
                i.consume_key(egui::Modifiers::COMMAND, egui::Key::S),
                i.consume_key(egui::Modifiers::COMMAND, egui::Key::R),
            )
        });
        let Some(s) = &mut self.session else { return };
        if undo {
            s.undo();
        }
        if redo {
            s.redo();
        }
        if save {
            s.save();
        }
        if reload {
            self.discard = Some(Discard::Reload);
        }
    }

    /// The unsaved-changes question, and leaving once a save asked for by it is done; returns
    /// the leave to carry out now.
    fn leave_dialog(&mut self, ctx: &egui::Context) -> Option<Leave> {
        if let Some(leave) = self.leave_after_save
            && let Some(s) = &self.session
            && s.settled()
        {
            if s.dirty {
                self.leave_after_save = None;
            } else {
                return Some(leave);
            }
        }
        let leave = self.leave?;
        let mut choice = None;
        egui::Modal::new(egui::Id::unique("unsaved")).show(ctx, |ui| {
            ui.heading("Unsaved changes");
            ui.label("The robot is running edits that are not saved to its config file.");
            ui.horizontal(|ui| {
                if ui.button("Save and leave").clicked() {
                    choice = Some(0);
                }
                if ui.button("Leave without saving").clicked() {
                    choice = Some(1);
                }
                if ui.button("Cancel").clicked() {
                    choice = Some(2);
                }
            });
        });
        match choice {
            Some(0) => {
                if let Some(s) = &mut self.session {
                    s.save();
                }
                self.leave = None;
                self.leave_after_save = Some(leave);
                None
            }
            Some(1) => Some(leave),
            Some(2) => {
                self.leave = None;
                None
            }
            _ => None,
        }
    }

    /// Reload and Revert drop unsaved edits: at once if there are none, else once confirmed.
    fn discard_dialog(&mut self, ctx: &egui::Context) {
        let Some(what) = self.discard else { return };
        let Some(s) = &mut self.session else { return };
        let run = |s: &mut Session| match what {
            Discard::Reload => s.reload(),
            Discard::Revert => s.revert(),
        };
        if !s.dirty && !s.busy() {
            run(s);
            self.discard = None;
            return;
        }
        let (title, verb) = match what {
            Discard::Reload => ("Reload the robot's file?", "Reload"),
            Discard::Revert => ("Drop the unsaved changes?", "Revert"),
        };
        let mut choice = None;
        egui::Modal::new(egui::Id::unique("discard")).show(ctx, |ui| {
            ui.heading(title);
            ui.label("The robot is running edits that are not saved; they will be lost.");
            ui.horizontal(|ui| {
                if ui.button(verb).clicked() {
                    choice = Some(true);
                }
                if ui.button("Cancel").clicked() {
                    choice = Some(false);
                }
            });
        });
        match choice {
            Some(true) => {
                run(s);
                self.discard = None;
            }
            Some(false) => self.discard = None,
            None => {}
        }
    }
}

/// Writes an RGB picture as PNG, atomically.
fn save_png(path: &std::path::Path, img: &omicam::frame::RgbImage) -> std::io::Result<()> {
    use image::ImageEncoder;
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png)
        .write_image(&img.data, img.width, img.height, image::ExtendedColorType::Rgb8)
        .map_err(std::io::Error::other)?;
    omicam::atomic_file::write(path, &png)
}

/// Starts the Rerun viewer on a recording (it reads MCAP with protobuf schemas directly), or
/// says how to install it.
fn open_in_rerun(path: &std::path::Path) -> (bool, String) {
    match omicam::record::find_rerun() {
        Some(viewer) => match std::process::Command::new(&viewer).arg(path).spawn() {
            Ok(_) => (false, format!("opened {} in {}", path.display(), viewer.display())),
            Err(e) => (true, format!("cannot start {}: {e}", viewer.display())),
        },
        None => (
            true,
            format!(
                "no `rerun` viewer on the PATH: {}, then click again; it opens this MCAP file directly",
                omicam::record::RERUN_INSTALL_HINT
            ),
        ),
    }
}

/// The classes the field view reads: the ball and the goals, by role.
fn roles_of(cfg: &omicam::config::Config) -> Roles {
    use omicam::field::GoalColour;
    use omicam::vision::ClassRole;
    let id = |role| cfg.class_with_role(role).map(|i| i as u32);
    Roles {
        ball: id(ClassRole::Ball),
        goals: [(ClassRole::YellowGoal, GoalColour::Yellow), (ClassRole::BlueGoal, GoalColour::Blue)]
            .into_iter()
            .filter_map(|(role, colour)| id(role).map(|i| (i, colour)))
            .collect(),
    }
}

/// An action that drops unsaved edits, waiting for the user to confirm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Discard {
    Reload,
    Revert,
}

/// What the user is leaving by.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Leave {
    /// The Disconnect button.
    Disconnect,
    /// Closing the window.
    CloseWindow,
}

/// What the middle of the window shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MainView {
    /// The selected robot's camera with the tuning tabs.
    #[default]
    Camera,
    /// The field with every robot.
    Field,
}

/// The side panel's tabs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Tab {
    /// The threshold editor.
    #[default]
    Thresholds,
    /// Mirror calibration.
    Calibration,
    /// The camera's controls and automatic exposure.
    Camera,
    /// The config view.
    Config,
}

fn notice_ui(ui: &mut egui::Ui, notice: Option<&Notice>) {
    let Some(n) = notice else { return };
    let colour = if n.error { Color32::from_rgb(255, 110, 90) } else { Color32::from_rgb(140, 210, 140) };
    ui.label(RichText::new(&n.text).color(colour));
    for (field, reason) in &n.fields {
        ui.label(RichText::new(format!("  {field}: {reason}")).color(colour).small());
    }
}

fn hover_ui(ui: &mut egui::Ui, hovered: Option<([u32; 2], [u8; 3])>, raw: Option<([u32; 2], [u8; 3])>) {
    ui.label(RichText::new("Pixel under the pointer").strong());
    match hovered {
        Some(([x, y], jpeg)) => {
            // The robot's own colour once it answered for this pixel; the JPEG's until then.
            let (rgb, from) = match raw {
                Some((p, c)) if p == [x, y] => (c, "raw"),
                _ => (jpeg, "JPEG"),
            };
            ui.horizontal(|ui| {
                let (r, _) = ui.allocate_exact_size(egui::vec2(14.0, 14.0), egui::Sense::hover());
                ui.painter().rect_filled(r, 2.0, Color32::from_rgb(rgb[0], rgb[1], rgb[2]));
                ui.label(format!("({x}, {y}) {from}"));
            });
            ui.label(RichText::new(sampling::describe(rgb)).monospace());
        }
        None => {
            ui.label(RichText::new("hover over the image").weak());
        }
    }
}

/// The robot's link to its controller in the status bar: up with its rates, or why it is down.
/// The mirror correction the localiser needed this frame: a hint that the mirror moved.
fn mirror_correction_label(ui: &mut egui::Ui, c: &pb::MirrorCorrection) {
    ui.label(RichText::new(format!("mirror corrected x{:.3}", c.scale)).color(Color32::from_rgb(255, 190, 60)))
        .on_hover_text(format!(
            "The configured mirror model did not fit this frame's lines; the pose was found with its distances x{:.3}, \
             aspect {:.3} and the centre moved ({:+.1}, {:+.1}) px. The mirror may have moved since it was \
             calibrated: recalibrate it (Mirror tab).",
            c.scale, c.aspect, c.centre_shift_x_px, c.centre_shift_y_px
        ));
}

fn controller_link_label(ui: &mut egui::Ui, l: &pb::LinkState) {
    let (text, colour) = if l.up {
        (format!("controller {:.0} Hz out, {:.0} Hz in", l.sent_hz, l.received_hz), Color32::from_rgb(120, 220, 140))
    } else {
        ("controller down".to_string(), Color32::from_rgb(255, 140, 80))
    };
    let mut detail = format!(
        "{}: {} summaries sent, {} reports taken, {} bad frames, {} garbage bytes skipped",
        l.target, l.sent, l.received, l.bad_frames, l.garbage_bytes
    );
    if !l.error.is_empty() {
        detail.push_str(&format!("\n{}", l.error));
    }
    ui.label(RichText::new(text).color(colour)).on_hover_text(detail);
}
