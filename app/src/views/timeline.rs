//! The replay view's timeline: a scrub bar with the game clock and frame number, event markers
//! coloured by kind (with a legend, a kind filter and hover text), play, pause, speed, step,
//! jump to the previous or next event or to a typed time; plots over the recording with the
//! cursor at the current frame (a click seeks); A/B against another config; export.

use egui::{Color32, Rect, RichText, Stroke, pos2, vec2};
use egui_plot::{Line, LineStyle, Plot, VLine};
use omicam_protocol::pb;

use crate::replay::{FramePoint, MarkerKind, Review, Timeline, clock, decimate, parse_clock};

/// Speeds offered (the server takes 0.25 to 8).
pub const SPEEDS: [f32; 6] = [0.25, 0.5, 1.0, 2.0, 4.0, 8.0];

/// Where the replay is, as the robot's frames say.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReplayAt {
    /// The recorded frame on screen.
    pub frame: u64,
    /// Playing speed.
    pub speed: f32,
    /// Looping at the end.
    pub looping: bool,
    /// The replay server is paused.
    pub paused: bool,
    /// The app holds the replay server's token.
    pub can_control: bool,
}

/// What the user asked the replay to do.
#[derive(Debug, Clone, PartialEq)]
pub enum ReplayAction {
    /// Show this recorded frame.
    Seek(u64),
    /// Step frames (negative: back).
    Step(i32),
    /// Play or pause.
    Paused(bool),
    /// Change speed.
    Speed(f32),
    /// Loop at the end, or stop there.
    Looping(bool),
    /// Re-run with the replay server's running (edited) config as B.
    AbEdited,
    /// Re-run with a config file, or a venue profile's file, as B.
    AbFile(String),
    /// Save B's TOML to a file.
    SaveB(String),
    /// Save B's calibration as a venue profile of this name beside the recording.
    SaveBProfile(String),
    /// Put B's calibration in force on another robot of the app (by index), unsaved.
    SendB(usize),
    /// Write the marked part as a recording of its own.
    Cut(String),
    /// Export the figures between two frames as CSV.
    ExportCsv(String, u64, u64),
    /// Open the recording in the Rerun viewer.
    OpenInRerun,
    /// Convert the recording to a Rerun file.
    ExportRrd(String),
    /// Save the frame on screen, with its masks and boxes, as a PNG.
    SavePng(String),
}

/// A marker kind's colour.
pub fn marker_colour(kind: MarkerKind) -> Color32 {
    match kind {
        MarkerKind::Lost => Color32::from_rgb(255, 80, 70),
        MarkerKind::Relocalised => Color32::from_rgb(255, 190, 60),
        MarkerKind::Jump => Color32::from_rgb(230, 120, 255),
        MarkerKind::Config => Color32::from_rgb(120, 200, 255),
        MarkerKind::BallSeen => Color32::from_rgb(255, 150, 40),
        MarkerKind::BallUnseen => Color32::from_rgb(140, 90, 40),
        MarkerKind::Camera => Color32::from_rgb(255, 255, 255),
        MarkerKind::Gap => Color32::from_gray(140),
        MarkerKind::Other => Color32::from_rgb(120, 220, 160),
    }
}

/// Draws the timeline panel's contents; returns what the user asked for.
pub fn timeline_ui(ui: &mut egui::Ui, review: &mut Review, at: ReplayAt) -> Vec<ReplayAction> {
    let mut actions = Vec::new();
    review.poll_export();
    if review.exporting.is_some() {
        ui.ctx().request_repaint_after(std::time::Duration::from_millis(200));
    }
    let current = review.timeline.point(at.frame).cloned();
    let now_s = current.as_ref().map_or(0.0, |p| p.time_s);
    let duration_s = review.timeline.duration_s;
    if let Some(n) = &review.notice {
        ui.label(RichText::new(n).color(Color32::from_rgb(255, 190, 60)));
    }
    ui.horizontal(|ui| {
        let name = review.path.file_name().map_or_else(String::new, |n| n.to_string_lossy().to_string());
        ui.label(RichText::new(name).strong());
        ui.label(RichText::new(format!("{} / {}", clock(now_s), clock(duration_s))).monospace().size(16.0));
        ui.label(RichText::new(format!("frame {}", at.frame)).monospace());
        ui.separator();
        let enabled = at.can_control;
        if ui
            .add_enabled(enabled, egui::Button::new("< event"))
            .on_hover_text("Previous event of a kind shown (Page Up)")
            .clicked()
            && let Some(n) = review.next_stop(at.frame, false)
        {
            actions.push(ReplayAction::Seek(n));
        }
        if ui.add_enabled(enabled, egui::Button::new("-1")).on_hover_text("Back one frame (Left)").clicked() {
            actions.push(ReplayAction::Step(-1));
        }
        let play = if at.paused { "Play" } else { "Pause" };
        if ui.add_enabled(enabled, egui::Button::new(play)).on_hover_text("Space").clicked() {
            actions.push(ReplayAction::Paused(!at.paused));
        }
        if ui.add_enabled(enabled, egui::Button::new("+1")).on_hover_text("Forward one frame (Right)").clicked() {
            actions.push(ReplayAction::Step(1));
        }
        if ui
            .add_enabled(enabled, egui::Button::new("event >"))
            .on_hover_text("Next event of a kind shown (Page Down)")
            .clicked()
            && let Some(n) = review.next_stop(at.frame, true)
        {
            actions.push(ReplayAction::Seek(n));
        }
        egui::ComboBox::from_id_salt("replay speed").selected_text(format!("{}x", at.speed)).show_ui(ui, |ui| {
            for s in SPEEDS {
                if ui.selectable_label((at.speed - s).abs() < 1e-3, format!("{s}x")).clicked() {
                    actions.push(ReplayAction::Speed(s));
                }
            }
        });
        let mut looping = at.looping;
        if ui.checkbox(&mut looping, "loop").changed() {
            actions.push(ReplayAction::Looping(looping));
        }
        ui.separator();
        let typed = ui.add(egui::TextEdit::singleline(&mut review.typed_time).hint_text("mm:ss.s").desired_width(70.0));
        let go = ui.button("Go to").clicked() || (typed.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter)));
        if go {
            match parse_clock(&review.typed_time).and_then(|s| review.timeline.frame_at(s)) {
                Some(n) => actions.push(ReplayAction::Seek(n)),
                None => review.message = Some((true, format!("`{}`: expected a time like 01:15.2", review.typed_time))),
            }
        }
        ui.separator();
        ui.checkbox(&mut review.plots, "plots");
        if ui.button("Open in Rerun").on_hover_text("Rerun reads MCAP recordings directly").clicked() {
            actions.push(ReplayAction::OpenInRerun);
        }
    });
    if let Some(n) = scrub_bar(ui, review, at.frame) {
        actions.push(ReplayAction::Seek(n));
    }
    legend(ui, review);
    if let Some(p) = &current {
        ui.label(RichText::new(recorded_line(p)).monospace().small());
    }
    ab_ui(ui, review, at, &mut actions);
    if review.plots
        && let Some(n) = plots(ui, review, now_s)
    {
        actions.push(ReplayAction::Seek(n));
    }
    if let Some((error, text)) = &review.message {
        let colour = if *error { Color32::from_rgb(255, 110, 90) } else { Color32::from_rgb(140, 210, 140) };
        ui.label(RichText::new(text).color(colour));
    }
    actions
}

/// The recorded figures of the frame on screen.
fn recorded_line(p: &FramePoint) -> String {
    let status = format!("{:?}", p.status).to_lowercase();
    let pose = p.pose.map_or_else(
        || "no pose".to_string(),
        |q| format!("({:.1}, {:.1}) cm {:.1}° ± ({:.1}, {:.1})", q[0], q[1], q[2], p.sigma[0], p.sigma[1]),
    );
    let ball = p.ball.map_or_else(|| "ball unseen".to_string(), |b| format!("ball {:.0} cm at {:.0}°", b[0], b[1]));
    format!("recorded: {status} at {pose} · cost {:.3} · {} inliers · {ball}", p.cost, p.inliers)
}

/// The bar: markers by kind, A/B differences in a row of their own, the cursor; dragging seeks.
fn scrub_bar(ui: &mut egui::Ui, review: &Review, frame: u64) -> Option<u64> {
    let t = &review.timeline;
    let width = ui.available_width();
    let (rect, resp) = ui.allocate_exact_size(vec2(width, 34.0), egui::Sense::click_and_drag());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 3.0, Color32::from_gray(35));
    let span = t.duration_s.max(1e-6);
    let x_of = |s: f64| rect.left() + (s / span) as f32 * rect.width();
    let s_of = |x: f32| f64::from((x - rect.left()) / rect.width()).clamp(0.0, 1.0) * span;
    // Where the robot had no pose: a dark red band along the bottom.
    let mut lost_from: Option<f64> = None;
    for p in &t.points {
        let lost = p.pose.is_none();
        match (lost, lost_from) {
            (true, None) => lost_from = Some(p.time_s),
            (false, Some(a)) => {
                painter.rect_filled(
                    Rect::from_min_max(pos2(x_of(a), rect.bottom() - 5.0), pos2(x_of(p.time_s), rect.bottom())),
                    0.0,
                    Color32::from_rgb(120, 30, 30),
                );
                lost_from = None;
            }
            _ => {}
        }
    }
    if let Some(a) = lost_from {
        painter.rect_filled(
            Rect::from_min_max(pos2(x_of(a), rect.bottom() - 5.0), pos2(rect.right(), rect.bottom())),
            0.0,
            Color32::from_rgb(120, 30, 30),
        );
    }
    let mut hovered_marker = None;
    let hover = resp.hover_pos();
    for m in t.markers.iter().filter(|m| review.shown.contains(&m.kind)) {
        let x = x_of(m.time_s);
        let c = marker_colour(m.kind);
        painter.line_segment([pos2(x, rect.top() + 2.0), pos2(x, rect.top() + 20.0)], Stroke::new(2.0, c));
        if hover.is_some_and(|h| (h.x - x).abs() < 4.0 && h.y < rect.top() + 22.0) {
            hovered_marker = Some(m);
        }
    }
    if let Some((a, b)) = review.marked()
        && let (Some(pa), Some(pb)) = (t.point(a), t.point(b))
    {
        let band = Rect::from_min_max(
            pos2(x_of(pa.time_s), rect.top()),
            pos2(x_of(pb.time_s).max(x_of(pa.time_s) + 2.0), rect.bottom()),
        );
        painter.rect_filled(band, 0.0, Color32::from_rgba_unmultiplied(120, 200, 255, 40));
    }
    if let Some(r) = review.ab.as_ref().and_then(|a| a.result()) {
        for n in &r.differing {
            if let Some(p) = t.point(*n) {
                let x = x_of(p.time_s);
                painter.line_segment(
                    [pos2(x, rect.top() + 22.0), pos2(x, rect.top() + 28.0)],
                    Stroke::new(1.0, Color32::from_rgb(255, 255, 120)),
                );
            }
        }
    }
    if let Some(p) = t.point(frame) {
        let x = x_of(p.time_s);
        painter.line_segment([pos2(x, rect.top()), pos2(x, rect.bottom())], Stroke::new(2.0, Color32::WHITE));
    }
    if let Some(m) = hovered_marker {
        resp.clone().on_hover_text(format!(
            "{} · {} · frame {}: {}",
            m.kind.name(),
            clock(m.time_s),
            m.frame_number,
            m.text
        ));
    } else if let Some(h) = hover {
        let s = s_of(h.x);
        resp.clone().on_hover_text(format!("{} · frame {}", clock(s), t.frame_at(s).unwrap_or(0)));
    }
    if (resp.dragged() || resp.clicked())
        && let Some(p) = resp.interact_pointer_pos()
    {
        return t.frame_at(s_of(p.x)).filter(|&n| n != frame);
    }
    None
}

/// Marker colours with a checkbox each (what is shown and jumped between), and "A ≠ B".
fn legend(ui: &mut egui::Ui, review: &mut Review) {
    ui.horizontal_wrapped(|ui| {
        for kind in MarkerKind::ALL {
            let count = review.timeline.markers.iter().filter(|m| m.kind == kind).count();
            if count == 0 {
                continue;
            }
            let (r, _) = ui.allocate_exact_size(vec2(10.0, 10.0), egui::Sense::hover());
            ui.painter().rect_filled(r, 2.0, marker_colour(kind));
            let mut on = review.shown.contains(&kind);
            if ui.checkbox(&mut on, format!("{} ({count})", kind.name())).changed() {
                if on {
                    review.shown.insert(kind);
                } else {
                    review.shown.remove(&kind);
                }
            }
        }
        if review.ab.as_ref().is_some_and(|a| a.result().is_some()) {
            let (r, _) = ui.allocate_exact_size(vec2(10.0, 10.0), egui::Sense::hover());
            ui.painter().rect_filled(r, 2.0, Color32::from_rgb(255, 255, 120));
            ui.checkbox(&mut review.jump_differences, "A and B differ (jump between them)");
        }
    });
}

/// Choosing B, the run's progress, the comparison table, keeping B.
fn ab_ui(ui: &mut egui::Ui, review: &mut Review, at: ReplayAt, actions: &mut Vec<ReplayAction>) {
    ui.horizontal(|ui| {
        ui.label(RichText::new("A/B").strong()).on_hover_text(
            "A: what the robot recorded. B: the recording re-run with another config, frame by frame, as `omicam replay` does",
        );
        ui.checkbox(&mut review.beside, "A beside B")
            .on_hover_text("The frame as the robot saw it (A, its masks made again from the recorded config) beside the live re-run (B)");
        let running = review.ab.as_ref().is_some_and(|a| a.running());
        if ui
            .add_enabled(!running, egui::Button::new("Re-run with the edited config"))
            .on_hover_text("B = the config the replay runs now: tune on a paused frame, then compare every frame")
            .clicked()
        {
            actions.push(ReplayAction::AbEdited);
        }
        ui.add(egui::TextEdit::singleline(&mut review.b_file).hint_text("or a config file").desired_width(220.0));
        if ui
            .add_enabled(!running && !review.b_file.trim().is_empty(), egui::Button::new("Re-run with file"))
            .on_hover_text("A whole config, or a venue profile (its [vision] and [stream] over the recorded config)")
            .clicked()
        {
            actions.push(ReplayAction::AbFile(review.b_file.trim().to_string()));
        }
        if !review.profiles.is_empty() {
            ui.add_enabled_ui(!running, |ui| {
                ui.menu_button("B from a venue profile", |ui| {
                    for (name, path) in &review.profiles {
                        if ui.button(name).on_hover_text(path.display().to_string()).clicked() {
                            actions.push(ReplayAction::AbFile(path.display().to_string()));
                            ui.close();
                        }
                    }
                });
            });
        }
    });
    ui.horizontal(|ui| {
        ui.label("Part:");
        if ui.button("Mark in").on_hover_text("The part starts at this frame (I)").clicked() {
            review.range.0 = Some(at.frame);
        }
        if ui.button("Mark out").on_hover_text("The part ends at this frame (O)").clicked() {
            review.range.1 = Some(at.frame);
        }
        match review.marked() {
            Some((a, b)) => {
                let (ta, tb) = (review.timeline.point(a), review.timeline.point(b));
                let span =
                    ta.zip(tb).map_or(String::new(), |(p, q)| format!(" ({} to {})", clock(p.time_s), clock(q.time_s)));
                ui.label(format!("frames {a} to {b}{span}"));
                if ui.button("Clear").clicked() {
                    review.range = (None, None);
                }
                ui.add(egui::TextEdit::singleline(&mut review.cut_to).desired_width(260.0));
                if ui
                    .button("Save part .mcap")
                    .on_hover_text("The part as a recording of its own: pictures, inputs, events and its config")
                    .clicked()
                {
                    actions.push(ReplayAction::Cut(review.cut_to.clone()));
                }
            }
            None => {
                ui.label(RichText::new("the whole recording (mark a part to export only it)").weak());
            }
        }
    });
    ui.horizontal(|ui| {
        ui.label("Export:");
        ui.add(egui::TextEdit::singleline(&mut review.csv_to).desired_width(300.0));
        if ui.button("Save CSV").on_hover_text("Every recorded frame's figures (and B's, after a re-run), of the part when one is marked").clicked() {
            let last = review.timeline.points.last().map_or(0, |p| p.frame_number);
            let (a, b) = review.marked().unwrap_or((0, last));
            actions.push(ReplayAction::ExportCsv(review.csv_to.clone(), a, b));
        }
        if ui.button("Save frame PNG").on_hover_text("The frame on screen with its masks and boxes (A white)").clicked()
        {
            actions.push(ReplayAction::SavePng(review.png_path(at.frame)));
        }
        ui.add(egui::TextEdit::singleline(&mut review.rrd_to).desired_width(260.0));
        if ui
            .add_enabled(review.exporting.is_none(), egui::Button::new("Save .rrd"))
            .on_hover_text("A Rerun file of the recording (of the part, when one is marked), made by Rerun's converter (`rerun mcap convert`)")
            .clicked()
        {
            actions.push(ReplayAction::ExportRrd(review.rrd_to.clone()));
        }
    });
    let Some(ab) = &review.ab else { return };
    if ab.running() {
        let (done, total) = ab.progress();
        ui.add(egui::ProgressBar::new(done as f32 / total.max(1) as f32).text(format!("B: frame {done} of {total}")));
        ui.ctx().request_repaint_after(std::time::Duration::from_millis(100));
        return;
    }
    if let Some(e) = ab.error() {
        ui.label(RichText::new(format!("B failed: {e}")).color(Color32::from_rgb(255, 110, 90)));
        return;
    }
    let Some(r) = ab.result() else { return };
    let c = &r.comparison;
    ui.label(format!(
        "B ({}): {} frames at {:.0} fps; {} differ from A; pose differs on {} (median {:.2} cm, max {:.2} cm)",
        ab.label,
        c.frames,
        c.fps,
        r.differing.len(),
        c.pose_differing,
        c.pose_difference_cm.median,
        c.pose_difference_cm.max
    ));
    egui::Grid::new("ab table").striped(true).show(ui, |ui| {
        ui.label(RichText::new("class").strong());
        ui.label(RichText::new("B sees, A not").strong());
        ui.label(RichText::new("A sees, B not").strong());
        ui.label(RichText::new("frames differing").strong());
        ui.end_row();
        for row in r.by_class.iter().filter(|row| row.differing > 0 || row.a_only > 0 || row.b_only > 0) {
            ui.label(&row.class);
            ui.label(row.b_only.to_string());
            ui.label(row.a_only.to_string());
            ui.label(row.differing.to_string());
            ui.end_row();
        }
    });
    let save_to = review.save_b_to.clone();
    ui.horizontal(|ui| {
        ui.label("Keep B:");
        ui.add(egui::TextEdit::singleline(&mut review.save_b_to).desired_width(300.0));
        if ui
            .button("Save B")
            .on_hover_text("Written atomically; load it on the robot with `omicam config` or the app")
            .clicked()
        {
            actions.push(ReplayAction::SaveB(save_to));
        }
        ui.separator();
        ui.add(egui::TextEdit::singleline(&mut review.profile_name).hint_text("profile name").desired_width(140.0));
        let name = review.profile_name.trim().to_string();
        if ui
            .add_enabled(!name.is_empty(), egui::Button::new("Save B as profile"))
            .on_hover_text(format!(
                "B's [vision] and [stream] as a venue profile in {}",
                review.profiles_dir().display()
            ))
            .clicked()
        {
            actions.push(ReplayAction::SaveBProfile(name));
        }
        ui.add_enabled_ui(!review.targets.is_empty(), |ui| {
            ui.menu_button("Send B to robot", |ui| {
                for (index, name) in &review.targets {
                    if ui
                        .button(name)
                        .on_hover_text("Puts B's calibration in force there, unsaved: save it on that robot to keep it")
                        .clicked()
                    {
                        actions.push(ReplayAction::SendB(*index));
                        ui.close();
                    }
                }
            });
        })
        .response
        .on_disabled_hover_text("No other robot connected with the token");
    });
}

/// A figure over the recording as plot points. A plot is a few hundred points wide: more than
/// 2,000 per series only costs time.
fn series<F: Fn(&FramePoint) -> Option<f64> + ?Sized>(tl: &Timeline, f: &F) -> Vec<[f64; 2]> {
    decimate(tl.points.iter().filter_map(|p| f(p).map(|v| [p.time_s, v])).collect(), 2000)
}

/// One figure of a frame, for a plot.
type Figure = dyn Fn(&FramePoint) -> Option<f64>;
/// A plotted line: its name, figure and colour.
type Series<'a> = (&'a str, &'a Figure, Color32);

/// Plots over the whole recording, A solid and B dashed, with the cursor at `now_s`; a click
/// returns the frame under the pointer.
fn plots(ui: &mut egui::Ui, review: &mut Review, now_s: f64) -> Option<u64> {
    let t = &review.timeline;
    let b: Option<&Timeline> = review.ab.as_ref().and_then(|a| a.result()).map(|r| &r.timeline);
    let mut clicked = None;
    let mut plot = |ui: &mut egui::Ui, id: &str, label: &str, lines: &[Series<'_>]| {
        ui.label(RichText::new(label).small());
        Plot::new(id).height(60.0).link_axis(egui::Id::unique("replay plots"), [true, false]).allow_scroll(false).show(
            ui,
            |p| {
                for (name, f, colour) in lines {
                    p.line(Line::new(*name, series(t, f)).color(*colour));
                    if let Some(b) = b {
                        p.line(
                            Line::new(format!("{name} (B)"), series(b, f))
                                .color(colour.gamma_multiply(0.8))
                                .style(LineStyle::dashed_dense()),
                        );
                    }
                }
                p.vline(VLine::new("now", now_s).color(Color32::WHITE));
                if p.response().clicked()
                    && let Some(at) = p.pointer_coordinate()
                {
                    clicked = t.frame_at(at.x);
                }
            },
        );
    };
    plot(
        ui,
        "replay ball",
        "ball distance cm · bearing deg",
        &[
            ("distance", &|p| p.ball.map(|b| b[0]), Color32::from_rgb(255, 150, 40)),
            ("bearing", &|p| p.ball.map(|b| b[1]), Color32::from_rgb(255, 220, 120)),
        ],
    );
    plot(
        ui,
        "replay pose",
        "pose x, y cm · heading deg",
        &[
            ("x", &|p| p.pose.map(|q| q[0]), Color32::from_rgb(255, 110, 90)),
            ("y", &|p| p.pose.map(|q| q[1]), Color32::from_rgb(90, 220, 120)),
            ("heading", &|p| p.pose.map(|q| q[2]), Color32::from_rgb(120, 200, 255)),
        ],
    );
    plot(
        ui,
        "replay sigma",
        "sigma x, y cm",
        &[
            ("sigma x", &|p| p.pose.map(|_| p.sigma[0]), Color32::from_rgb(255, 110, 90)),
            ("sigma y", &|p| p.pose.map(|_| p.sigma[1]), Color32::from_rgb(90, 220, 120)),
        ],
    );
    plot(
        ui,
        "replay fit",
        "cost per point · inliers / 100",
        &[
            ("cost", &|p| Some(p.cost), Color32::from_rgb(255, 190, 60)),
            ("inliers", &|p| Some(f64::from(p.inliers) / 100.0), Color32::from_rgb(90, 220, 120)),
        ],
    );
    let names = t.stage_names.clone();
    let palette = super::PALETTE;
    let fns: Vec<Box<Figure>> = (0..names.len())
        .map(|i| Box::new(move |p: &FramePoint| p.stages_ms.get(i).copied().filter(|v| v.is_finite())) as Box<_>)
        .collect();
    let lines: Vec<Series<'_>> = names
        .iter()
        .zip(&fns)
        .enumerate()
        .map(|(i, (n, f))| (n.as_str(), f.as_ref(), palette[i % palette.len()]))
        .collect();
    plot(ui, "replay stages", "per-stage time ms", &lines);
    clicked
}

/// The replay's speed, looping and frame from a frame's stats.
pub fn replay_at(state: Option<&pb::ReplayState>, paused: bool, can_control: bool) -> ReplayAt {
    let s = state.copied().unwrap_or_default();
    ReplayAt {
        frame: s.recorded_frame,
        speed: if s.speed > 0.0 { s.speed } else { 1.0 },
        looping: s.looping,
        paused,
        can_control,
    }
}
