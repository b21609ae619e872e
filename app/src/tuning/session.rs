//! The robot's config as the app edits it.
//!
//! Every edit is checked locally with the server's own validation (the server crate is a
//! library), applied to a local copy at once so the editor never waits, recorded for undo, and
//! sent as one `SetConfig` at a time: while one is in flight, newer values of the same keys
//! replace older queued ones, so a slider drag costs one round trip per frame, not one per
//! mouse event. Replies are folded back in by tag.

use std::collections::HashMap;
use std::time::Instant;

use omicam::config::{Config, FieldProblem};
use omicam::config_edit::{ConfigEditor, EditError};
use omicam_protocol::pb::{self, envelope::Body};

use super::history::{History, KeyChange};
use crate::connection::Reply;

/// A message for the user about the last request.
#[derive(Debug, Clone, PartialEq)]
pub struct Notice {
    /// True for a refusal or failure.
    pub error: bool,
    /// What happened.
    pub text: String,
    /// Problems by key, for a refused edit.
    pub fields: Vec<(String, String)>,
}

impl Notice {
    fn info(text: impl Into<String>) -> Self {
        Self { error: false, text: text.into(), fields: Vec::new() }
    }

    fn refused(text: impl Into<String>, fields: Vec<(String, String)>) -> Self {
        Self { error: true, text: text.into(), fields }
    }
}

/// How long the last edit took to show up in the stream.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EditDelay {
    /// `effective_frame - arrived_after_frame`: 1 means the very next processed frame used it.
    pub frames: u64,
    /// From sending the edit to its first frame on screen.
    pub ms: Option<f64>,
}

#[derive(Debug, Clone)]
enum Pending {
    Set(Instant, Vec<(String, String)>),
    Get,
    Save,
    Reload,
    Revert,
    Pause(bool),
    ShowSetFrame(String),
    ListProfiles,
    SaveProfile(String),
    LoadProfile(String),
    Apply(String),
    Diff(String, String),
    Pixels,
}

/// The config session with one robot.
pub struct Session {
    editor: ConfigEditor,
    config: Config,
    /// The running config differs from the robot's file (as the robot last said, or since an edit).
    pub dirty: bool,
    /// The robot's config file, empty if it runs without one.
    pub path: String,
    /// Whether this client may change things (it sent the robot's token).
    pub can_control: bool,
    /// Undo and redo.
    pub history: History,
    /// Whether processing is paused on the robot.
    pub paused: bool,
    /// While paused, the frame the robot holds (re-processed on every edit); the screen shows
    /// it once a frame numbered at least this has arrived.
    pub held_frame: Option<u64>,
    /// Names of the robot's venue profiles (after [`Session::list_profiles`]).
    pub profiles: Vec<String>,
    /// The last profile diff: `(a, b, lines)`.
    pub diff: Option<(String, String, Vec<String>)>,
    /// The last notice.
    pub notice: Option<Notice>,
    /// The last edit's delay.
    pub edit_delay: Option<EditDelay>,
    queued: Vec<(String, String)>,
    set_in_flight: bool,
    save_after_edits: bool,
    awaiting_frame: Option<(u64, Instant)>,
    pending: HashMap<u64, Pending>,
    pixels: HashMap<u64, Result<pb::Pixels, String>>,
    outbox: Vec<(u64, Body)>,
    next_tag: u64,
}

fn problems_of(e: EditError) -> Vec<FieldProblem> {
    match e {
        EditError::Refused(p) => p,
        other => vec![FieldProblem { field: "config".into(), reason: other.to_string() }],
    }
}

impl Session {
    /// A session over the config text the robot sent in its Welcome.
    pub fn new(welcome: &pb::Welcome) -> Result<Self, String> {
        let editor = ConfigEditor::new(&welcome.config_toml, None).map_err(|e| e.to_string())?;
        let config = Config::from_toml_str(&welcome.config_toml, "robot config").map_err(|e| e.to_string())?;
        Ok(Self {
            editor,
            config,
            dirty: false,
            path: String::new(),
            can_control: welcome.capabilities.iter().any(|c| c == "control"),
            history: History::default(),
            paused: false,
            held_frame: None,
            profiles: Vec::new(),
            diff: None,
            notice: None,
            edit_delay: None,
            queued: Vec::new(),
            set_in_flight: false,
            save_after_edits: false,
            awaiting_frame: None,
            pending: HashMap::new(),
            pixels: HashMap::new(),
            outbox: Vec::new(),
            next_tag: 1,
        })
    }

    /// The running config as this app knows it (its own edits included at once).
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The running config's TOML text, with the file's comments.
    pub fn text(&self) -> String {
        self.editor.text()
    }

    /// One key's value as TOML.
    pub fn value(&self, key: &str) -> Result<String, FieldProblem> {
        self.editor.get(key)
    }

    /// Whether edits are still on their way to the robot.
    pub fn busy(&self) -> bool {
        self.set_in_flight || !self.queued.is_empty()
    }

    /// Whether a save waits for edits to reach the robot first.
    pub fn save_pending(&self) -> bool {
        self.save_after_edits
    }

    /// Checks edits against the server's rules without applying them.
    pub fn check(&self, edits: &[(String, String)]) -> Result<(), Vec<FieldProblem>> {
        self.editor.clone().set(edits).map(|_| ()).map_err(problems_of)
    }

    fn watch_only() -> Vec<FieldProblem> {
        vec![FieldProblem {
            field: "token".into(),
            reason: "watch only: reconnect with the robot's token (omicam.token next to its config) to change it"
                .into(),
        }]
    }

    /// Applies edits locally, records them for undo as `label` (edits sharing `gesture` merge
    /// into one step) and queues them for the robot. Nothing changes if any edit is invalid.
    pub fn edit(
        &mut self,
        label: &str,
        edits: Vec<(String, String)>,
        gesture: Option<u64>,
    ) -> Result<(), Vec<FieldProblem>> {
        if !self.can_control {
            return Err(Self::watch_only());
        }
        // A key the document omits has its default: the core's, as the parsed config holds it,
        // so undoing its first edit writes that value back.
        let effective = ConfigEditor::detached(&self.config);
        let before: Vec<String> =
            edits.iter().map(|(k, _)| self.editor.get(k).or_else(|_| effective.get(k)).unwrap_or_default()).collect();
        self.apply(&edits)?;
        let changes = edits
            .iter()
            .zip(before)
            .filter(|((_, after), before)| after != before)
            .map(|((key, after), before)| KeyChange { key: key.clone(), before, after: after.clone() })
            .collect::<Vec<_>>();
        if !changes.is_empty() {
            self.history.record(label, changes, gesture);
        }
        Ok(())
    }

    fn apply(&mut self, edits: &[(String, String)]) -> Result<(), Vec<FieldProblem>> {
        let cfg = self.editor.set(edits).map_err(problems_of)?;
        self.config = cfg;
        for (k, v) in edits {
            match self.queued.iter_mut().find(|(q, _)| q == k) {
                Some(q) => q.1 = v.clone(),
                None => self.queued.push((k.clone(), v.clone())),
            }
        }
        Ok(())
    }

    /// Undoes the newest action (sending the exact prior values); false if there is none.
    pub fn undo(&mut self) -> bool {
        self.step_history(true)
    }

    /// Redoes the newest undone action; false if there is none.
    pub fn redo(&mut self) -> bool {
        self.step_history(false)
    }

    fn step_history(&mut self, back: bool) -> bool {
        if !self.can_control {
            return false;
        }
        let (verb, peeked) = if back { ("undo", self.history.peek_undo()) } else { ("redo", self.history.peek_redo()) };
        let Some((label, edits)) = peeked else { return false };
        // The step moves only if it applies (a class renamed since cannot be undone).
        match self.apply(&edits) {
            Ok(()) => {
                if back {
                    self.history.undo();
                } else {
                    self.history.redo();
                }
                let done = if back { "Undid" } else { "Redid" };
                self.notice = Some(Notice::info(format!("{done} {label}")));
            }
            Err(p) => self.notice = Some(Notice::refused(format!("Cannot {verb} {label}"), pairs(p))),
        }
        true
    }

    /// Queues a request for the app to send; its reply comes back to [`Session::handle`] with
    /// the same tag.
    fn send(&mut self, body: Body, what: Pending) -> u64 {
        let tag = self.next_tag;
        self.next_tag += 1;
        self.outbox.push((tag, body));
        self.pending.insert(tag, what);
        tag
    }

    /// The requests to send, in order, with the tags their replies must carry. The session
    /// touches no socket: the app sends these and hands the replies to [`Session::handle`].
    pub fn take_outbox(&mut self) -> Vec<(u64, Body)> {
        std::mem::take(&mut self.outbox)
    }

    /// A request from the outbox could not be sent (the link is busy or gone): edits go back
    /// to the queue for the next try, anything else is dropped with a notice.
    pub fn not_sent(&mut self, tag: u64) {
        match self.pending.remove(&tag) {
            Some(Pending::Set(_, mut edits)) => {
                self.set_in_flight = false;
                edits.append(&mut self.queued);
                self.queued = edits;
            }
            Some(_) => self.notice = Some(Notice::refused("The connection is busy or gone; try again", Vec::new())),
            None => {}
        }
    }

    /// Asks for the running config (text, dirty flag, file).
    pub fn refresh(&mut self) {
        self.send(Body::GetConfig(pb::GetConfig { key: String::new() }), Pending::Get);
    }

    /// Saves the running config on the robot, after every edit made so far has reached it.
    pub fn save(&mut self) {
        self.save_after_edits = true;
        self.flush();
        self.save_if_due();
    }

    /// Reloads the robot's config file (refused, keeping the running config, if it is invalid).
    pub fn reload(&mut self) {
        self.send(Body::ReloadConfig(pb::ReloadConfig {}), Pending::Reload);
    }

    /// Drops unsaved changes on the robot.
    pub fn revert(&mut self) {
        self.send(Body::RevertConfig(pb::RevertConfig {}), Pending::Revert);
    }

    /// Pauses or resumes processing.
    pub fn set_paused(&mut self, paused: bool) {
        self.send(Body::SetPaused(pb::SetPaused { paused }), Pending::Pause(paused));
    }

    /// Pauses the robot on a frame of one of its frame sets (needs the token): masks, sampling
    /// and edits then work on that picture; resuming goes back to the camera.
    pub fn show_set_frame(&mut self, set: &str, file: &str) {
        let body = Body::ShowSetFrame(pb::ShowSetFrame { set: set.into(), file: file.into() });
        self.send(body, Pending::ShowSetFrame(file.to_string()));
    }

    /// Asks for the robot's venue profiles.
    pub fn list_profiles(&mut self) {
        self.send(Body::ListProfiles(pb::ListProfiles {}), Pending::ListProfiles);
    }

    /// Saves the running calibration as profile `name`.
    pub fn save_profile(&mut self, name: &str) {
        self.flush();
        self.send(Body::SaveProfile(pb::SaveProfile { name: name.into() }), Pending::SaveProfile(name.into()));
    }

    /// Puts profile `name` in force as an unsaved edit.
    pub fn load_profile(&mut self, name: &str) {
        self.send(Body::LoadProfile(pb::LoadProfile { name: name.into() }), Pending::LoadProfile(name.into()));
    }

    /// Puts calibration sections (`[vision]`, `[stream]`) from `origin` in force as an unsaved
    /// edit: a config tuned on a recording, kept onto this robot.
    pub fn apply_sections(&mut self, toml: &str, origin: &str) {
        let body = Body::ApplySections(pb::ApplySections { toml: toml.into(), origin: origin.into() });
        self.send(body, Pending::Apply(origin.into()));
    }

    /// Asks how two profiles differ (`running` is the running config).
    pub fn diff_profiles(&mut self, a: &str, b: &str) {
        self.send(Body::DiffProfiles(pb::DiffProfiles { a: a.into(), b: b.into() }), Pending::Diff(a.into(), b.into()));
    }

    /// Asks for the raw pixels of `rect` (crop pixels) of frame `frame_number` (the one on
    /// screen; 0 = the newest); the reply
    /// comes from [`Session::take_pixels`] with the returned tag.
    pub fn request_pixels(&mut self, rect: pb::Rect, frame_number: u64) -> u64 {
        self.send(Body::GetPixels(pb::GetPixels { rect: Some(rect), max_pixels: 0, frame_number }), Pending::Pixels)
    }

    /// The raw pixels asked for with `tag`, once they arrived (or why they did not).
    pub fn take_pixels(&mut self, tag: u64) -> Option<Result<pb::Pixels, String>> {
        self.pixels.remove(&tag)
    }

    /// Sends queued edits if none are in flight.
    pub fn flush(&mut self) {
        if self.set_in_flight || self.queued.is_empty() {
            return;
        }
        let queued = std::mem::take(&mut self.queued);
        let edits = queued
            .iter()
            .map(|(key, value_toml)| pb::ConfigEdit { key: key.clone(), value_toml: value_toml.clone() })
            .collect();
        // The edits ride with the request: one that cannot be sent (a full command queue on a
        // slow link) puts them back for the next frame instead of losing them.
        self.send(Body::SetConfig(pb::SetConfig { edits }), Pending::Set(Instant::now(), queued));
        self.set_in_flight = true;
    }

    fn save_if_due(&mut self) {
        if self.save_after_edits && !self.busy() {
            self.save_after_edits = false;
            self.send(Body::SaveConfig(pb::SaveConfig {}), Pending::Save);
        }
    }

    /// Notes that `frame_number` is on screen (to time the last edit).
    pub fn frame_shown(&mut self, frame_number: u64) {
        if let Some((effective, sent)) = self.awaiting_frame
            && frame_number >= effective
        {
            if let Some(d) = &mut self.edit_delay {
                d.ms = Some(sent.elapsed().as_secs_f64() * 1000.0);
            }
            self.awaiting_frame = None;
        }
    }

    /// Folds in the replies meant for this session; returns the ones that are not.
    pub fn handle(&mut self, replies: Vec<Reply>) -> Vec<Reply> {
        let mut rest = Vec::new();
        for r in replies {
            match self.pending.remove(&r.tag) {
                Some(p) => self.handle_one(r.tag, p, r.body),
                None => rest.push(r),
            }
        }
        self.flush();
        self.save_if_due();
        rest
    }

    fn handle_one(&mut self, tag: u64, what: Pending, body: Body) {
        if matches!(what, Pending::Pixels) {
            let result = match body {
                Body::Pixels(p) => Ok(p),
                Body::Error(e) => Err(e.message),
                other => Err(format!("unexpected reply {other:?}")),
            };
            self.pixels.insert(tag, result);
            return;
        }
        if let Body::Error(e) = &body {
            let fields = e.fields.iter().map(|f| (f.field.clone(), f.reason.clone())).collect();
            let what_failed = match &what {
                Pending::Set(..) => "Edit refused",
                Pending::Get => "Cannot read the config",
                Pending::Save => "Save failed",
                Pending::Reload => "Reload refused",
                Pending::Revert => "Revert failed",
                Pending::Pause(_) => "Pause refused",
                Pending::ShowSetFrame(_) => "Showing the set frame was refused",
                Pending::ListProfiles | Pending::Diff(..) => "Profiles",
                Pending::SaveProfile(_) => "Saving the profile failed",
                Pending::LoadProfile(_) => "Loading the profile was refused",
                Pending::Apply(_) => "The sections were refused",
                Pending::Pixels => "Pixels",
            };
            self.notice = Some(Notice::refused(format!("{what_failed}: {}", e.message), fields));
            if matches!(what, Pending::Set(..)) {
                // The local copy took an edit the robot refused: take the robot's again.
                self.set_in_flight = false;
                self.queued.clear();
                self.refresh();
            }
            return;
        }
        match (what, body) {
            (Pending::Set(sent, _), Body::Ack(a)) => {
                self.set_in_flight = false;
                self.dirty = true;
                self.edit_delay =
                    Some(EditDelay { frames: a.effective_frame.saturating_sub(a.arrived_after_frame), ms: None });
                self.awaiting_frame = Some((a.effective_frame, sent));
                if self.queued.is_empty() {
                    self.refresh();
                }
            }
            (Pending::Get, Body::ConfigReply(c)) => {
                self.dirty = c.dirty;
                self.path = c.path.clone();
                // Newer local edits are on their way; the robot's copy will catch up with them.
                if !self.busy() {
                    match (ConfigEditor::new(&c.toml, None), Config::from_toml_str(&c.toml, "robot config")) {
                        (Ok(editor), Ok(config)) => {
                            self.editor = editor;
                            self.config = config;
                        }
                        (Err(e), _) => {
                            self.notice = Some(Notice::refused(format!("The robot's config: {e}"), Vec::new()))
                        }
                        (_, Err(e)) => {
                            self.notice = Some(Notice::refused(format!("The robot's config: {e}"), Vec::new()))
                        }
                    }
                }
            }
            (Pending::Save, Body::Ack(_)) => {
                self.dirty = false;
                self.notice = Some(Notice::info(format!("Saved {}", self.path)));
                self.refresh();
            }
            (Pending::Reload, Body::Ack(a)) => {
                self.notice =
                    Some(Notice::info(format!("Reloaded from the file; frame {} uses it", a.effective_frame)));
                self.refresh();
            }
            (Pending::Revert, Body::Ack(_)) => {
                self.notice = Some(Notice::info("Unsaved changes dropped"));
                self.refresh();
            }
            (Pending::Pause(p), Body::Ack(a)) => {
                self.paused = p;
                self.held_frame = p.then_some(a.held_frame);
            }
            (Pending::ShowSetFrame(file), Body::Ack(a)) => {
                self.paused = true;
                self.held_frame = Some(a.held_frame);
                self.notice = Some(Notice::info(format!(
                    "Showing {file} (paused on frame {}): sample and edit on it; Resume goes back to the camera",
                    a.held_frame
                )));
            }
            (Pending::ListProfiles, Body::ProfileList(l)) => self.profiles = l.names,
            (Pending::SaveProfile(name), Body::Ack(_)) => {
                self.notice = Some(Notice::info(format!("Saved profile {name}")));
                self.list_profiles();
            }
            (Pending::LoadProfile(name), Body::Ack(a)) => {
                self.notice =
                    Some(Notice::info(format!("Profile {name} in force from frame {} (unsaved)", a.effective_frame)));
                self.refresh();
            }
            (Pending::Apply(origin), Body::Ack(a)) => {
                self.notice =
                    Some(Notice::info(format!("{origin} in force from frame {} (unsaved)", a.effective_frame)));
                self.refresh();
            }
            (Pending::Diff(a, b), Body::ProfileDiff(d)) => self.diff = Some((a, b, d.lines)),
            (_, other) => tracing::warn!("unexpected reply: {other:?}"),
        }
    }

    /// Whether every request has been answered and no edit waits to be sent (to leave cleanly
    /// after Save).
    pub fn settled(&self) -> bool {
        self.pending.is_empty() && self.queued.is_empty() && !self.save_after_edits
    }
}

fn pairs(p: Vec<FieldProblem>) -> Vec<(String, String)> {
    p.into_iter().map(|p| (p.field, p.reason)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn session() -> Session {
        let welcome = pb::Welcome {
            config_toml: omicam::config::DEFAULT_CONFIG_TOML.into(),
            capabilities: vec!["control".into()],
            ..Default::default()
        };
        Session::new(&welcome).expect("the shipped config")
    }

    fn reply(tag: u64, body: Body) -> Vec<Reply> {
        vec![Reply { tag, body }]
    }

    fn ack(effective_frame: u64) -> Body {
        Body::Ack(pb::Ack { effective_frame, arrived_after_frame: effective_frame - 1, held_frame: 0 })
    }

    /// The one SetConfig in `outbox`, as (tag, edits).
    fn set_config(outbox: &[(u64, Body)]) -> (u64, Vec<(String, String)>) {
        let sets: Vec<_> = outbox
            .iter()
            .filter_map(|(t, b)| match b {
                Body::SetConfig(s) => {
                    Some((*t, s.edits.iter().map(|e| (e.key.clone(), e.value_toml.clone())).collect()))
                }
                _ => None,
            })
            .collect();
        assert_eq!(sets.len(), 1, "one SetConfig in {outbox:?}");
        sets.into_iter().next().unwrap_or_default()
    }

    #[test]
    fn edits_go_out_one_request_at_a_time_and_newer_values_replace_queued_ones() {
        let mut s = session();
        s.edit("fps", vec![("stream.max_fps".into(), "20.0".into())], None).expect("valid");
        s.flush();
        let (tag, edits) = set_config(&s.take_outbox());
        assert_eq!(edits, [("stream.max_fps".to_string(), "20.0".to_string())]);
        // While it is in flight, two more values of the key: only the newest will go.
        s.edit("fps", vec![("stream.max_fps".into(), "21.0".into())], Some(1)).expect("valid");
        s.edit("fps", vec![("stream.max_fps".into(), "22.0".into())], Some(1)).expect("valid");
        s.flush();
        assert!(s.take_outbox().is_empty(), "nothing more until the robot answers");
        assert!(!s.settled());
        s.handle(reply(tag, ack(7)));
        assert!(s.dirty, "the robot runs an unsaved edit");
        assert_eq!(s.edit_delay.map(|d| d.frames), Some(1));
        let (tag2, edits) = set_config(&s.take_outbox());
        assert_eq!(edits, [("stream.max_fps".to_string(), "22.0".to_string())]);
        s.handle(reply(tag2, ack(9)));
        assert_eq!(s.config().stream.max_fps, 22.0);
        assert_eq!(s.history.undo_len(), 2, "a gesture is one step");
    }

    #[test]
    fn an_edit_the_link_could_not_take_is_kept_and_sent_again() {
        let mut s = session();
        s.edit("q", vec![("stream.jpeg_quality".into(), "55".into())], None).expect("valid");
        s.flush();
        let (tag, _) = set_config(&s.take_outbox());
        s.not_sent(tag);
        s.edit("fps", vec![("stream.max_fps".into(), "12.0".into())], None).expect("valid");
        s.flush();
        let (_, edits) = set_config(&s.take_outbox());
        assert_eq!(
            edits,
            [("stream.jpeg_quality".to_string(), "55".to_string()), ("stream.max_fps".to_string(), "12.0".to_string())],
            "the unsent edit first, then the newer one"
        );
    }

    #[test]
    fn a_refusal_names_each_key_and_save_waits_for_the_edits_in_flight() {
        let mut s = session();
        s.edit("q", vec![("stream.jpeg_quality".into(), "55".into())], None).expect("valid");
        s.save();
        let out = s.take_outbox();
        let (tag, _) = set_config(&out);
        assert!(!out.iter().any(|(_, b)| matches!(b, Body::SaveConfig(_))), "no save before the edit is in force");
        let refusal = pb::Error {
            code: pb::ErrorCode::InvalidValue as i32,
            message: "config change refused; nothing changed".into(),
            fields: vec![pb::FieldError { field: "stream.jpeg_quality".into(), reason: "expected 1 to 100".into() }],
        };
        s.handle(reply(tag, Body::Error(refusal)));
        let notice = s.notice.clone().expect("a notice");
        assert!(notice.error && notice.fields.iter().any(|(k, _)| k == "stream.jpeg_quality"), "{notice:?}");
        // A local edit that is invalid never leaves the app.
        let bad = s.edit("q", vec![("stream.jpeg_quality".into(), "600".into())], None).unwrap_err();
        assert_eq!(bad[0].field, "stream.jpeg_quality");
    }

    #[test]
    fn pixels_come_back_by_tag_and_a_watcher_sends_no_change() {
        let mut s = session();
        let tag = s.request_pixels(pb::Rect { x: 1, y: 2, width: 1, height: 1 }, 42);
        let out = s.take_outbox();
        assert!(matches!(&out[..], [(t, Body::GetPixels(g))] if *t == tag && g.frame_number == 42), "{out:?}");
        let pixels = pb::Pixels { frame_number: 42, rgb: vec![1, 2, 3], ..Default::default() };
        assert!(s.handle(reply(tag, Body::Pixels(pixels))).is_empty(), "the reply is the session's");
        assert_eq!(s.take_pixels(tag).and_then(Result::ok).map(|p| p.rgb), Some(vec![1, 2, 3]));
        assert!(s.handle(reply(999, ack(1))).len() == 1, "a reply it did not ask for is handed back");
        s.can_control = false;
        assert!(s.edit("q", vec![("stream.jpeg_quality".into(), "55".into())], None).is_err());
        s.flush();
        assert!(s.take_outbox().is_empty());
    }

    #[test]
    fn undoing_the_first_edit_of_an_omitted_key_writes_the_cores_default_back() {
        let mut s = session();
        for (key, value, default) in [
            ("vision.classes[ball].min_roundness", "0.5", "0.0"),
            ("vision.classes[ball].downscale", "0.5", "1.0"),
            ("vision.classes[ball].robot_mask", "false", "true"),
            ("vision.classes[line].exclude", "[{ min = [0, 0, 0], max = [1, 1, 1] }]", "[]"),
        ] {
            assert!(s.value(key).is_err(), "{key} is omitted from the shipped config");
            s.edit(key, vec![(key.into(), value.into())], None).expect("valid");
            assert!(s.undo(), "{key} can be undone");
            assert_eq!(s.value(key).ok().as_deref(), Some(default), "{key} is back at the core's default");
        }
    }
}
