//! Every request a client can send, sorted into those that only read the robot and those that
//! change it. A change runs only with an [`Authorised`], which only the token check makes, and
//! [`Request::sort`] has no catch-all arm: a new message cannot compile until it is sorted.

use std::time::Duration;

use omicam_protocol::body_name;
use omicam_protocol::pb::{self, envelope::Body};
use tokio::sync::watch;

use super::encode::StreamParams;
use crate::config::FieldProblem;
use crate::config_edit::EditError;
use crate::coords::{OdometryDelta, Pose};
use crate::core::{CoreCommand, CoreHandle, now_us};
use crate::record::{Rate, RecordOptions, Recorder};

/// A request from a client, sorted by whether it changes the robot.
#[derive(Debug)]
pub enum Request {
    /// Reads the robot or sets this client's own stream: anyone may.
    Read(Read),
    /// Changes the robot for everyone: needs the token.
    Change(Change),
}

/// Requests that leave the robot as it is.
#[derive(Debug)]
pub enum Read {
    /// The running config, or one key of it.
    GetConfig(pb::GetConfig),
    /// Raw pixels of a held frame, for colour sampling.
    GetPixels(pb::GetPixels),
    /// The venue profiles' names.
    ListProfiles,
    /// How two profiles differ.
    DiffProfiles(pb::DiffProfiles),
    /// A clock exchange.
    Ping(pb::Ping),
    /// The localiser's cost around a held frame's pose.
    GetCostmap(pb::GetCostmap),
    /// The field the localiser runs on.
    GetField,
    /// This client's own stream settings (masks, quality, rate): the robot is unchanged.
    SetStreamSettings(pb::SetStreamSettings),
}

/// Requests that change the robot: its config, its file, its pause state or its pose.
#[derive(Debug)]
pub enum Change {
    /// Edits keys of the running config.
    SetConfig(pb::SetConfig),
    /// Writes the running config to its file.
    SaveConfig,
    /// Reads the config file again.
    ReloadConfig,
    /// Drops unsaved edits.
    RevertConfig,
    /// Pauses or resumes processing.
    SetPaused(pb::SetPaused),
    /// Saves a venue profile.
    SaveProfile(pb::SaveProfile),
    /// Puts a venue profile in force.
    LoadProfile(pb::LoadProfile),
    /// Puts calibration sections sent by the client in force.
    ApplySections(pb::ApplySections),
    /// Places the robot.
    SetPose(pb::SetPose),
    /// Drops the pose so the next frame searches the whole field.
    Relocalise,
    /// Motion the robot measured.
    Odometry(pb::Odometry),
    /// Starts a recording in the server's recording directory.
    StartRecording(pb::StartRecording),
    /// Stops the recording.
    StopRecording,
    /// Moves a replay (seek, step, speed): what every client sees.
    ReplayControl(pb::ReplayControl),
    /// Saves the newest camera frame to a frame set on the robot.
    CaptureFrame(pb::CaptureFrame),
    /// Runs the vision on every frame of a frame set.
    CheckFrameSet(pb::CheckFrameSet),
    ShowSetFrame(pb::ShowSetFrame),
}

impl Change {
    /// Whether this change is allowed on a read-only robot: only what turns read-only off
    /// (`server.read_only` edits alone, or reloading the file).
    pub fn lifts_read_only(&self) -> bool {
        match self {
            Change::SetConfig(s) => !s.edits.is_empty() && s.edits.iter().all(|e| e.key.trim() == "server.read_only"),
            Change::ReloadConfig => true,
            _ => false,
        }
    }

    /// The message's name, for refusals and logs.
    pub fn name(&self) -> &'static str {
        match self {
            Change::SetConfig(_) => "SetConfig",
            Change::SaveConfig => "SaveConfig",
            Change::ReloadConfig => "ReloadConfig",
            Change::RevertConfig => "RevertConfig",
            Change::SetPaused(_) => "SetPaused",
            Change::SaveProfile(_) => "SaveProfile",
            Change::LoadProfile(_) => "LoadProfile",
            Change::ApplySections(_) => "ApplySections",
            Change::SetPose(_) => "SetPose",
            Change::Relocalise => "Relocalise",
            Change::Odometry(_) => "Odometry",
            Change::StartRecording(_) => "StartRecording",
            Change::StopRecording => "StopRecording",
            Change::ReplayControl(_) => "ReplayControl",
            Change::CaptureFrame(_) => "CaptureFrame",
            Change::CheckFrameSet(_) => "CheckFrameSet",
            Change::ShowSetFrame(_) => "ShowSetFrame",
        }
    }
}

impl Request {
    /// Sorts a message from a connected client; one that is not a request (a reply, a frame, a
    /// second Hello, nothing) is refused with its name.
    pub fn sort(body: Option<Body>) -> Result<Request, String> {
        let not_a_request = |b: &Body| format!("{} is not a request this server accepts", body_name(Some(b)));
        let Some(body) = body else { return Err("an empty message is not a request".into()) };
        Ok(match body {
            Body::GetConfig(g) => Request::Read(Read::GetConfig(g)),
            Body::GetPixels(g) => Request::Read(Read::GetPixels(g)),
            Body::ListProfiles(_) => Request::Read(Read::ListProfiles),
            Body::DiffProfiles(d) => Request::Read(Read::DiffProfiles(d)),
            Body::Ping(p) => Request::Read(Read::Ping(p)),
            Body::GetCostmap(g) => Request::Read(Read::GetCostmap(g)),
            Body::GetField(_) => Request::Read(Read::GetField),
            Body::SetStreamSettings(s) => Request::Read(Read::SetStreamSettings(s)),
            Body::SetConfig(s) => Request::Change(Change::SetConfig(s)),
            Body::SaveConfig(_) => Request::Change(Change::SaveConfig),
            Body::ReloadConfig(_) => Request::Change(Change::ReloadConfig),
            Body::RevertConfig(_) => Request::Change(Change::RevertConfig),
            Body::SetPaused(p) => Request::Change(Change::SetPaused(p)),
            Body::SaveProfile(p) => Request::Change(Change::SaveProfile(p)),
            Body::LoadProfile(p) => Request::Change(Change::LoadProfile(p)),
            Body::ApplySections(a) => Request::Change(Change::ApplySections(a)),
            Body::CaptureFrame(c) => Request::Change(Change::CaptureFrame(c)),
            Body::CheckFrameSet(c) => Request::Change(Change::CheckFrameSet(c)),
            Body::ShowSetFrame(c) => Request::Change(Change::ShowSetFrame(c)),
            Body::SetPose(p) => Request::Change(Change::SetPose(p)),
            Body::Relocalise(_) => Request::Change(Change::Relocalise),
            Body::Odometry(o) => Request::Change(Change::Odometry(o)),
            Body::StartRecording(r) => Request::Change(Change::StartRecording(r)),
            Body::StopRecording(_) => Request::Change(Change::StopRecording),
            Body::ReplayControl(r) => Request::Change(Change::ReplayControl(r)),
            b @ (Body::Hello(_)
            | Body::Welcome(_)
            | Body::Error(_)
            | Body::Frame(_)
            | Body::Ack(_)
            | Body::Pong(_)
            | Body::ConfigReply(_)
            | Body::ProfileList(_)
            | Body::ProfileDiff(_)
            | Body::Pixels(_)
            | Body::RecordingReply(_)
            | Body::ReplayReply(_)
            | Body::CaptureReply(_)
            | Body::FrameSetReport(_)
            | Body::Costmap(_)
            | Body::Event(_)
            | Body::FieldReply(_)) => return Err(not_a_request(&b)),
        })
    }
}

/// Proof that a client sent the robot's token; only [`Authorised::check`] makes one.
#[derive(Debug)]
pub struct Authorised(());

impl Authorised {
    /// Checks the token a client sent against the robot's, in constant time.
    pub fn check(sent: &str, token: &str) -> Option<Authorised> {
        crate::token::matches(sent, token).then_some(Authorised(()))
    }
}

/// What requests act on: the core and this client's stream settings.
pub struct Context<'a> {
    /// The running core.
    pub core: &'a CoreHandle,
    /// This client's stream settings.
    pub params: &'a watch::Sender<StreamParams>,
    /// Number of classes, to check mask selections against.
    pub class_count: usize,
}

/// What [`respond`] did with a message, beside the reply, for the connection to log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Answered (or refused as malformed or read-only).
    Answered,
    /// A pause or resume was carried out (`true` for a pause).
    Paused(bool),
    /// A change refused for want of the token; its message name.
    Unauthorised(&'static str),
}

/// Answers one message from a connected client: sorts it, runs a read, runs a change only with
/// `authorised` and not on a read-only robot. The one dispatch the connection and the fuzzed
/// session share.
pub async fn respond(body: Option<Body>, authorised: Option<&Authorised>, cx: &Context<'_>) -> (Body, Outcome) {
    let change = match Request::sort(body) {
        Err(message) => return (error_body(pb::ErrorCode::BadRequest, message), Outcome::Answered),
        Ok(Request::Read(r)) => return (read(r, authorised.is_some(), cx).await, Outcome::Answered),
        Ok(Request::Change(change)) => change,
    };
    let Some(authorised) = authorised else {
        return (unauthorised(&change), Outcome::Unauthorised(change.name()));
    };
    if cx.core.config.get().server.read_only && !change.lifts_read_only() {
        let refusal = format!(
            "{} refused: the robot is read-only (server.read_only = true, e.g. for a match); \
             set server.read_only = false or reload its file first",
            change.name()
        );
        return (error_body(pb::ErrorCode::Unauthorised, refusal), Outcome::Answered);
    }
    let outcome = match &change {
        Change::SetPaused(p) => Outcome::Paused(p.paused),
        _ => Outcome::Answered,
    };
    (self::change(change, authorised, cx).await, outcome)
}

/// Answers a request that leaves the robot as it is, from a client with the token or without.
pub async fn read(request: Read, with_token: bool, cx: &Context<'_>) -> Body {
    let core = cx.core;
    match request {
        Read::GetConfig(g) => get_config(core, &g.key),
        Read::GetPixels(g) => get_pixels(core, &g),
        Read::ListProfiles => match core.config.read(crate::profiles::list) {
            Ok(names) => Body::ProfileList(pb::ProfileList { names }),
            Err(e) => edit_error(e),
        },
        Read::DiffProfiles(d) => match core.config.read(|e| crate::profiles::diff(e, &d.a, &d.b)) {
            Ok(lines) => Body::ProfileDiff(pb::ProfileDiff { lines }),
            Err(e) => edit_error(e),
        },
        Read::Ping(p) => Body::Pong(pb::Pong { client_time_us: p.client_time_us, server_time_us: now_us() }),
        Read::GetCostmap(g) => super::costmap::costmap(core, g, with_token).await,
        Read::GetField => super::costmap::field(core),
        Read::SetStreamSettings(s) => {
            let current = cx.params.borrow().clone();
            match current.merged(&s.settings.unwrap_or_default(), cx.class_count) {
                Ok(next) => {
                    cx.params.send_replace(next);
                    ack(0, 0)
                }
                Err(problems) => invalid("stream settings refused; nothing changed", problems),
            }
        }
    }
}

/// Carries out a change; only a client that sent the token holds the [`Authorised`] it needs.
pub async fn change(request: Change, _: &Authorised, cx: &Context<'_>) -> Body {
    let core = cx.core;
    match request {
        Change::SetConfig(s) => {
            let edits: Vec<(String, String)> = s.edits.into_iter().map(|e| (e.key, e.value_toml)).collect();
            edit_config(core, fitting_the_camera(core, move |e| e.set(&edits))).await
        }
        Change::SaveConfig => {
            let reply = edit_config(core, |e| e.save().map(|_| None)).await;
            if let Body::Ack(a) = &reply {
                let path = core.config.read(|e| e.path().map(|p| p.display().to_string()).unwrap_or_default());
                core.events.emit(crate::record::kind::CONFIG_SAVED, a.arrived_after_frame, path);
            }
            reply
        }
        Change::ReloadConfig => edit_config(core, |e| e.reload().map(Some)).await,
        Change::RevertConfig => edit_config(core, |e| e.revert().map(Some)).await,
        Change::SaveProfile(p) => edit_config(core, move |e| crate::profiles::save_as(e, &p.name).map(|_| None)).await,
        Change::LoadProfile(p) => {
            edit_config(core, fitting_the_camera(core, move |e| crate::profiles::load(e, &p.name))).await
        }
        Change::ApplySections(a) => {
            let origin = super::admission::loggable(&a.origin);
            edit_config(core, fitting_the_camera(core, move |e| crate::profiles::apply(e, &a.toml, &origin))).await
        }
        Change::SetPaused(p) => set_paused(core, p.paused).await,
        Change::SetPose(p) => set_pose(&core.commands, p).await,
        Change::Relocalise => relocalise(&core.commands).await,
        Change::Odometry(o) => odometry(&core.commands, &o),
        Change::StartRecording(r) => start_recording(core, r).await,
        Change::StopRecording => stop_recording(core).await,
        Change::ReplayControl(r) => replay_control(core, r).await,
        Change::CaptureFrame(c) => capture_frame(core, &c.set).await,
        Change::CheckFrameSet(c) => check_frame_set(core, &c.set).await,
        Change::ShowSetFrame(c) => show_set_frame(core, &c.set, &c.file).await,
    }
}

/// Starts a recording named by the server in its recording directory.
async fn start_recording(core: &CoreHandle, r: pb::StartRecording) -> Body {
    let rates = [("images_hz", r.images_hz), ("evidence_hz", r.evidence_hz), ("frames_hz", r.frames_hz)]
        .map(|(name, hz)| (name, Rate::from_protocol(hz)));
    let bad: Vec<FieldProblem> =
        rates.iter().filter_map(|(name, r)| r.as_ref().err().map(|reason| problem(name, reason.clone()))).collect();
    let [Ok(images), Ok(evidence), Ok(frames)] = rates.map(|(_, r)| r) else {
        return invalid("StartRecording refused", bad);
    };
    let Some(dir) = core.recording.dir() else {
        return error_body(
            pb::ErrorCode::BadRequest,
            "this server keeps no recordings: start it with --record-dir DIR".into(),
        );
    };
    if core.recording.is_recording() {
        return error_body(pb::ErrorCode::BadRequest, "a recording is already running: stop it first".into());
    }
    let robot = core.config.get().server.robot_name.clone();
    let path = dir.join(crate::record::file_name(&robot, &r.label, now_us()));
    let options = RecordOptions { images, evidence, frames };
    let slot = core.recording.clone();
    let started = tokio::task::spawn_blocking(move || {
        let recorder = Recorder::start(&path, options).map_err(|e| e.to_string())?;
        slot.start(recorder).map_err(|_| "a recording is already running: stop it first".to_string())?;
        Ok::<_, String>(slot.state())
    })
    .await;
    match started {
        Ok(Ok(state)) => {
            let path = state.as_ref().map(|s| s.path.clone()).unwrap_or_default();
            let newest = core.frames.borrow().as_ref().map_or(0, |f| f.frame_number);
            core.events.tell(crate::record::kind::RECORDING_STARTED, newest, path);
            Body::RecordingReply(pb::RecordingReply { state })
        }
        Ok(Err(e)) => error_body(pb::ErrorCode::Internal, e),
        Err(_) => internal("the recording did not start (the server is shutting down)"),
    }
}

/// Stops the recording, once its summary is written.
async fn stop_recording(core: &CoreHandle) -> Body {
    let slot = core.recording.clone();
    match tokio::task::spawn_blocking(move || slot.stop()).await {
        Ok(state) => Body::RecordingReply(pb::RecordingReply { state }),
        Err(_) => internal("the recording did not stop cleanly (the server is shutting down)"),
    }
}

/// Moves the replay; answered once the frame it lands on is published.
async fn replay_control(core: &CoreHandle, r: pb::ReplayControl) -> Body {
    let Some(op) = r.op else {
        return invalid(
            "ReplayControl refused",
            vec![problem("op", "expected seek_frame, seek_time_us, step, speed or looping".into())],
        );
    };
    let (reply, done) = tokio::sync::oneshot::channel();
    if core.commands.send(CoreCommand::Replay { op, reply }).is_err() {
        return internal("the frame loop has stopped");
    }
    match tokio::time::timeout(Duration::from_secs(5), done).await {
        Ok(Ok(Ok((effective_frame, state)))) => {
            Body::ReplayReply(pb::ReplayReply { state: Some(state), effective_frame })
        }
        Ok(Ok(Err(reason))) => invalid("ReplayControl refused", vec![problem("op", reason)]),
        Ok(Err(_)) => internal("the frame loop dropped the request"),
        Err(_) => internal("no frame was processed within 5 s"),
    }
}

/// The refusal of a change from a client without the token.
pub fn unauthorised(request: &Change) -> Body {
    error_body(
        pb::ErrorCode::Unauthorised,
        format!(
            "{} changes the robot and needs its token: connect with the token that `omicam serve` printed \
             at start (stored in omicam.token next to its config)",
            request.name()
        ),
    )
}

fn get_config(core: &CoreHandle, key: &str) -> Body {
    let generation = core.config.generation();
    core.config.read(|e| {
        let text = if key.is_empty() { Ok(e.text()) } else { e.get(key) };
        match text {
            Ok(toml) => Body::ConfigReply(pb::ConfigReply {
                toml,
                dirty: e.dirty(),
                path: e.path().map(|p| p.display().to_string()).unwrap_or_default(),
                generation,
                key: key.to_string(),
            }),
            Err(p) => invalid("GetConfig refused", vec![p]),
        }
    })
}

fn get_pixels(core: &CoreHandle, g: &pb::GetPixels) -> Body {
    let frame = if g.frame_number == 0 { core.frames.borrow().clone() } else { core.recent.get(g.frame_number) };
    if frame.is_none() && core.recent.span().is_none() {
        return error_body(pb::ErrorCode::BadRequest, "no frame has been processed yet".into());
    }
    let Some(frame) = frame else {
        let held = core.recent.span().map_or("none".to_string(), |(a, b)| format!("{a} to {b}"));
        let problem = FieldProblem {
            field: "frame_number".into(),
            reason: format!("frame {} is not held (held: {held}); pause to sample a moving scene", g.frame_number),
        };
        return invalid("GetPixels refused", vec![problem]);
    };
    match super::pixels::pixels_of(&frame.vision.view, frame.frame_number, g.rect.as_ref(), g.max_pixels) {
        Ok(p) => Body::Pixels(p),
        Err(problems) => invalid("GetPixels refused", problems),
    }
}

/// An edit refused, and undone, when its crop runs off the camera's frame (its size is that of
/// the newest frame; before the first frame nothing is known to check against). Reload and
/// revert are not held to it: a file must always be loadable, and the frame loop clamps.
fn fitting_the_camera(
    core: &CoreHandle,
    op: impl FnOnce(&mut crate::config_edit::ConfigEditor) -> Result<crate::config::Config, EditError> + Send + 'static,
) -> impl FnOnce(&mut crate::config_edit::ConfigEditor) -> Result<Option<crate::config::Config>, EditError> + Send + 'static
{
    let frame = core.frames.borrow().as_ref().map(|f| f.source_size);
    move |e| {
        let before = e.text();
        let cfg = op(e)?;
        if let Some(problem) = frame.and_then(|size| cfg.crop_problem(size)) {
            e.restore(&before)?;
            return Err(EditError::Refused(vec![problem]));
        }
        Ok(Some(cfg))
    }
}

/// Runs an editor operation; a changed config is acknowledged with the first frame that used it.
async fn edit_config(
    core: &CoreHandle,
    op: impl FnOnce(&mut crate::config_edit::ConfigEditor) -> Result<Option<crate::config::Config>, EditError>
    + Send
    + 'static,
) -> Body {
    // Saves fsync and profiles read and write files: off the runtime, so no other client waits.
    let store = core.config.clone();
    let published = core.frames.clone();
    let newest = move || published.borrow().as_ref().map_or(0, |f| f.frame_number);
    let Ok(result) = tokio::task::spawn_blocking(move || store.edit_noting(op, newest)).await else {
        return internal("the config edit did not finish (the server is shutting down)");
    };
    match result {
        Ok((None, arrived_after_frame)) => ack(0, arrived_after_frame),
        Ok((Some(generation), arrived_after_frame)) => {
            tracing::info!("config generation {generation} in force");
            let mut frames = core.frames.clone();
            let wait = frames.wait_for(|f| f.as_ref().is_some_and(|f| f.config_generation >= generation));
            // Paused or a stalled camera: the change is in force, but no frame has used it yet.
            let frame = match tokio::time::timeout(Duration::from_secs(5), wait).await {
                Ok(Ok(f)) => f.as_ref().map_or(0, |f| f.frame_number),
                _ => 0,
            };
            ack(frame, arrived_after_frame)
        }
        Err(e) => edit_error(e),
    }
}

fn edit_error(e: EditError) -> Body {
    match e {
        EditError::Refused(problems) => invalid("config change refused; nothing changed", problems),
        EditError::Load(_) => error_body(pb::ErrorCode::InvalidValue, e.to_string()),
        _ => error_body(pb::ErrorCode::Internal, e.to_string()),
    }
}

pub(super) fn invalid(message: &str, problems: Vec<FieldProblem>) -> Body {
    Body::Error(pb::Error {
        code: pb::ErrorCode::InvalidValue as i32,
        message: message.into(),
        fields: problems.into_iter().map(|p| pb::FieldError { field: p.field, reason: p.reason }).collect(),
    })
}

pub(super) fn problem(field: &str, reason: String) -> FieldProblem {
    FieldProblem { field: field.to_string(), reason }
}

fn non_finite(names_values: &[(&str, f32)]) -> Vec<FieldProblem> {
    names_values
        .iter()
        .filter(|(_, v)| !v.is_finite())
        .map(|(n, v)| problem(n, format!("expected a finite number, got {v}")))
        .collect()
}

/// `framesets/SET/` beside the robot's config (or the working directory without one), or the
/// refusal of a name that is not 1-64 letters, digits, - or _.
fn frame_set_dir(core: &CoreHandle, set: &str) -> Result<std::path::PathBuf, FieldProblem> {
    if !crate::profiles::is_plain_name(set) {
        let reason = format!("`{}`: expected 1-64 letters, digits, - or _", super::admission::loggable(set));
        return Err(problem("set", reason));
    }
    let base = core.config.read(|e| e.path().and_then(|p| p.parent()).map(std::path::Path::to_path_buf));
    Ok(base.unwrap_or_default().join("framesets").join(set))
}

/// Most frames a set check runs.
const MAX_SET_FRAMES: usize = 200;

async fn check_frame_set(core: &CoreHandle, set: &str) -> Body {
    let dir = match frame_set_dir(core, set) {
        Ok(d) => d,
        Err(p) => return invalid("CheckFrameSet refused", vec![p]),
    };
    let Some(files) = crate::frame_set::files(&dir, MAX_SET_FRAMES) else {
        let reason = format!("no frame set `{set}` on the robot (capture frames into it first)");
        return invalid("CheckFrameSet refused", vec![problem("set", reason)]);
    };
    let cfg = core.config.get();
    // The vision on a whole set takes a core for a while: one such job at a time, as cost maps.
    let Ok(_permit) = core.costmaps.clone().acquire_owned().await else {
        return internal("the server is shutting down");
    };
    match tokio::task::spawn_blocking(move || crate::frame_set::check(&cfg, &files)).await {
        Ok(Ok(frames)) => Body::FrameSetReport(pb::FrameSetReport { frames }),
        Ok(Err(why)) => error_body(pb::ErrorCode::Internal, format!("CheckFrameSet failed: {why}")),
        Err(_) => internal("the set check did not finish"),
    }
}

async fn show_set_frame(core: &CoreHandle, set: &str, file: &str) -> Body {
    let dir = match frame_set_dir(core, set) {
        Ok(d) => d,
        Err(p) => return invalid("ShowSetFrame refused", vec![p]),
    };
    let Some(files) = crate::frame_set::files(&dir, usize::MAX) else {
        let reason = format!("no frame set `{set}` on the robot (capture frames into it first)");
        return invalid("ShowSetFrame refused", vec![problem("set", reason)]);
    };
    // Only a file the set lists: a name is never joined to a path as it came.
    let Some(path) = files.into_iter().find(|p| p.file_name().is_some_and(|n| n.to_string_lossy() == file)) else {
        let reason = format!("`{}`: not a frame of set `{set}`", super::admission::loggable(file));
        return invalid("ShowSetFrame refused", vec![problem("file", reason)]);
    };
    let image = match tokio::task::spawn_blocking(move || crate::source::decode_image_file(&path)).await {
        Ok(Ok(image)) => image,
        Ok(Err(e)) => return error_body(pb::ErrorCode::Internal, format!("ShowSetFrame failed: {e}")),
        Err(_) => return internal("the decode did not finish"),
    };
    core.paused.store(true, std::sync::atomic::Ordering::Release);
    let (reply, shown) = tokio::sync::oneshot::channel();
    if core.commands.send(CoreCommand::Show { image, reply }).is_err() {
        return internal("the frame loop has stopped");
    }
    match tokio::time::timeout(Duration::from_secs(5), shown).await {
        Ok(Ok(frame)) => Body::Ack(pb::Ack { effective_frame: frame, held_frame: frame, arrived_after_frame: 0 }),
        Ok(Err(_)) => internal("the frame loop resumed before it showed the frame"),
        Err(_) => internal("the frame loop did not show the frame within 5 s"),
    }
}

async fn capture_frame(core: &CoreHandle, set: &str) -> Body {
    let dir = match frame_set_dir(core, set) {
        Ok(d) => d,
        Err(p) => return invalid("CaptureFrame refused", vec![p]),
    };
    let (reply, answer) = tokio::sync::oneshot::channel();
    if core.commands.send(CoreCommand::Capture { dir, reply }).is_err() {
        return internal("the frame loop has stopped");
    }
    match tokio::time::timeout(Duration::from_secs(5), answer).await {
        Ok(Ok(Ok((path, frame_number, frames_in_set)))) => {
            Body::CaptureReply(pb::CaptureReply { path: path.display().to_string(), frame_number, frames_in_set })
        }
        Ok(Ok(Err(why))) => error_body(pb::ErrorCode::Internal, format!("CaptureFrame failed: {why}")),
        _ => internal("the frame loop did not answer within 5 s"),
    }
}

fn odometry(commands: &std::sync::mpsc::Sender<CoreCommand>, o: &pb::Odometry) -> Body {
    let mut bad = non_finite(&[("forward_cm", o.forward_cm), ("left_cm", o.left_cm), ("turn_deg", o.turn_deg)]);
    if o.has_imu {
        bad.extend(non_finite(&[("imu_heading_deg", o.imu_heading_deg)]));
    }
    if !bad.is_empty() {
        return invalid("Odometry refused; nothing changed", bad);
    }
    let delta = OdometryDelta {
        forward_cm: f64::from(o.forward_cm),
        left_cm: f64::from(o.left_cm),
        heading_deg: f64::from(o.turn_deg),
    };
    let imu_heading_deg = o.has_imu.then_some(f64::from(o.imu_heading_deg));
    if commands.send(CoreCommand::Odometry { delta, imu_heading_deg }).is_err() {
        return internal("the frame loop has stopped");
    }
    ack(0, 0)
}

async fn set_pose(commands: &std::sync::mpsc::Sender<CoreCommand>, req: pb::SetPose) -> Body {
    let Some(p) = req.pose else {
        return invalid("SetPose refused", vec![problem("pose", "expected a pose".into())]);
    };
    let bad = non_finite(&[("pose.x_cm", p.x_cm), ("pose.y_cm", p.y_cm), ("pose.heading_deg", p.heading_deg)]);
    if !bad.is_empty() {
        return invalid("SetPose refused; nothing changed", bad);
    }
    let pose = Pose { x_cm: f64::from(p.x_cm), y_cm: f64::from(p.y_cm), heading_deg: f64::from(p.heading_deg) };
    let (reply, applied) = tokio::sync::oneshot::channel();
    if commands.send(CoreCommand::SetPose { pose, reply }).is_err() {
        return internal("the frame loop has stopped");
    }
    match tokio::time::timeout(Duration::from_secs(5), applied).await {
        Ok(Ok(frame)) => ack(frame, 0),
        Ok(Err(_)) => internal("the localiser is off (localisation.enabled = false): no pose to set"),
        Err(_) => internal("no frame was processed within 5 s (is the camera delivering?)"),
    }
}

async fn relocalise(commands: &std::sync::mpsc::Sender<CoreCommand>) -> Body {
    let (reply, applied) = tokio::sync::oneshot::channel();
    if commands.send(CoreCommand::Relocalise { reply }).is_err() {
        return internal("the frame loop has stopped");
    }
    match tokio::time::timeout(Duration::from_secs(5), applied).await {
        Ok(Ok(frame)) => ack(frame, 0),
        Ok(Err(_)) => internal("the localiser is off (localisation.enabled = false): nothing to relocalise"),
        Err(_) => internal("no frame was processed within 5 s (is the camera delivering?)"),
    }
}

/// Pauses or resumes; a pause is answered once the frame loop holds its frame, naming it, so a
/// client can wait until that frame is the one on its screen.
async fn set_paused(core: &CoreHandle, paused: bool) -> Body {
    core.paused.store(paused, std::sync::atomic::Ordering::Release);
    if !paused {
        return ack(0, 0);
    }
    let (reply, held) = tokio::sync::oneshot::channel();
    if core.commands.send(CoreCommand::Paused { reply }).is_err() {
        return internal("the frame loop has stopped");
    }
    match tokio::time::timeout(Duration::from_secs(5), held).await {
        Ok(Ok(held_frame)) => Body::Ack(pb::Ack { held_frame, ..Default::default() }),
        Ok(Err(_)) => ack(0, 0), // resumed by another client before the pause took effect
        Err(_) => internal("the frame loop did not pause within 5 s (is it stuck on the camera?)"),
    }
}

pub(super) fn internal(message: &str) -> Body {
    error_body(pb::ErrorCode::Internal, message.into())
}

pub(super) fn error_body(code: pb::ErrorCode, message: String) -> Body {
    Body::Error(pb::Error { code: code as i32, message, fields: vec![] })
}

fn ack(effective_frame: u64, arrived_after_frame: u64) -> Body {
    Body::Ack(pb::Ack { effective_frame, arrived_after_frame, held_frame: 0 })
}
