//! The mirror calibration view: the mirror centre (dragged on the image, or fitted to the
//! mirror's rim), tape marks clicked or detected along a ray, the table of (pixel radius, cm)
//! points with CSV import and export in the 2020 format, a fit with every figure, plots of the
//! curve (its extrapolated part dashed) and residuals, a dewarped top-down preview with a 10 cm
//! grid, and Apply / Save.
//!
//! Positions are kept in crop pixels, the config's unit; the image on screen may be scaled.

use egui::{Color32, ColorImage, Pos2, RichText, Stroke, TextureHandle, TextureOptions, vec2};
use egui_plot::{Legend, Line, LineStyle, Plot, Points};
use omicam::calibrate::auto::{self, AutoResult};
use omicam::calibrate::marks::{self, Mark, MarkConfig, Polarity};
use omicam::calibrate::{self, CalPoint, FitReport, ModelChoice, ModelKind, circle};
use omicam::coords;
use omicam::frame::RgbImage;
use omicam::vision::DewarpModel;

use crate::tuning::{Session, problems_text};

/// What a plain click on the image does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Tool {
    /// Adds a mark at the click, the next distance along.
    #[default]
    ClickMarks,
    /// Proposes marks along the ray from the centre to the click (the tape's far end).
    DetectAlongRay,
}

/// Side of the preview in cm (the robot in the middle).
pub const PREVIEW_CM: usize = 300;

/// UI state of the calibration view.
pub struct CalibrationView {
    /// The calibration points, outward.
    pub points: Vec<CalPoint>,
    /// Distance of the first mark, cm.
    pub first_cm: f64,
    /// Distance between marks, cm.
    pub step_cm: f64,
    /// What a click does.
    pub tool: Tool,
    /// White strips on carpet, or dark marks on white tape (the 2020 team's).
    pub polarity: Polarity,
    /// Marks proposed by detection, for the user to accept.
    pub proposals: Vec<Mark>,
    /// Where the detection ray ended (crop pixels).
    pub ray_end: Option<[f64; 2]>,
    /// Model to fit.
    pub model: ModelChoice,
    /// The last fit, or why it failed.
    pub fit: Option<Result<FitReport, String>>,
    /// Why `auto` chose its model.
    pub auto_reason: Option<String>,
    /// CSV file for import and export.
    pub csv_path: String,
    /// The last message (error or not).
    pub message: Option<(bool, String)>,
    /// The mirror centre being dragged, crop pixels; applied on release.
    pub dragged_centre: Option<[f64; 2]>,
    /// Show the dewarped preview.
    pub show_preview: bool,
    /// The known pose for calibrating from field lines: x, y (cm), heading (deg).
    pub line_pose: [f64; 3],
    /// The last calibration from field lines, or why it failed.
    pub line_result: Option<Result<AutoResult, String>>,
    line_job: Option<std::sync::mpsc::Receiver<Result<AutoResult, String>>>,
    preview: Option<TextureHandle>,
    preview_of: Option<(u64, String)>,
}

impl Default for CalibrationView {
    fn default() -> Self {
        Self {
            points: Vec::new(),
            first_cm: 5.0,
            step_cm: 5.0,
            tool: Tool::default(),
            polarity: Polarity::Bright,
            proposals: Vec::new(),
            ray_end: None,
            model: ModelChoice::Kind(ModelKind::Poly(5)),
            fit: None,
            auto_reason: None,
            csv_path: "calibration.csv".into(),
            message: None,
            dragged_centre: None,
            show_preview: true,
            line_pose: [0.0, 0.0, 0.0],
            line_result: None,
            line_job: None,
            preview: None,
            preview_of: None,
        }
    }
}

fn model_name(m: ModelChoice) -> String {
    match m {
        ModelChoice::Auto => "auto".into(),
        ModelChoice::Kind(k) => k.to_string(),
    }
}

/// The mirror centre and radius of the running config, crop pixels.
fn mirror(session: &Session) -> ([f64; 2], f64) {
    let v = &session.config().vision;
    (v.mirror_centre_px, v.mirror_radius_px)
}

impl CalibrationView {
    /// The centre marks are measured from: the one being dragged, else the config's.
    pub fn centre(&self, session: &Session) -> [f64; 2] {
        self.dragged_centre.unwrap_or(mirror(session).0)
    }

    /// The distance the next clicked mark gets.
    pub fn next_cm(&self) -> f64 {
        self.points.last().map_or(self.first_cm, |p| p.distance_cm + self.step_cm)
    }

    /// A mark clicked at `r` px from the centre: it gets the next distance, and the marks stay in
    /// order outward (a skipped mark clicked late is put in its place and the evenly spaced
    /// marks renumbered).
    fn add_mark(&mut self, r: f64) {
        let on_grid = |pts: &[CalPoint]| {
            pts.iter()
                .enumerate()
                .all(|(i, p)| (p.distance_cm - (self.first_cm + self.step_cm * i as f64)).abs() < 1e-9)
        };
        let numbered = on_grid(&self.points);
        let outward = self.points.last().is_none_or(|p| r > p.radius_px);
        self.points.push(CalPoint { radius_px: r, distance_cm: self.next_cm() });
        self.points.sort_by(|a, b| a.radius_px.total_cmp(&b.radius_px));
        if !outward {
            if numbered {
                for (i, p) in self.points.iter_mut().enumerate() {
                    p.distance_cm = self.first_cm + self.step_cm * i as f64;
                }
                self.message = Some((false, format!("mark at {r:.1} px inserted; marks renumbered outward")));
            } else {
                self.message =
                    Some((true, format!("mark at {r:.1} px is inside earlier marks: check its distance in the table")));
            }
        }
        self.fit = None;
    }

    /// A plain click at `at` (crop pixels) on the frame `pixels` (crop pixels scaled by `scale`).
    pub fn click(&mut self, session: &Session, at: [f64; 2], pixels: &RgbImage, scale: f64) {
        let c = self.centre(session);
        match self.tool {
            Tool::ClickMarks => self.add_mark((at[0] - c[0]).hypot(at[1] - c[1])),
            Tool::DetectAlongRay => {
                let v = &session.config().vision;
                let end = (at[0] - c[0]).hypot(at[1] - c[1]);
                let cfg = MarkConfig {
                    start_px: (v.robot_mask_radius_px + 2.0) * scale,
                    end_px: end * scale,
                    polarity: self.polarity,
                    ..MarkConfig::default()
                };
                let found =
                    marks::find_marks(pixels, [c[0] * scale, c[1] * scale], [at[0] * scale, at[1] * scale], &cfg);
                self.proposals = found.into_iter().map(|m| Mark { radius_px: m.radius_px / scale, ..m }).collect();
                self.ray_end = Some(at);
                self.message = Some((
                    self.proposals.is_empty(),
                    format!("{} strips found along the ray; accept them or click again", self.proposals.len()),
                ));
            }
        }
    }

    /// Accepts the proposed marks as the table (first at `first_cm`, then every `step_cm`).
    pub fn accept_proposals(&mut self) {
        self.points = marks::to_points(&self.proposals, self.first_cm, self.step_cm);
        self.proposals.clear();
        self.fit = None;
    }

    /// Fits the chosen model to the points.
    pub fn run_fit(&mut self, mirror_radius_px: f64) {
        self.auto_reason = None;
        self.fit = Some(match self.model {
            ModelChoice::Kind(k) => calibrate::report(k, &self.points, mirror_radius_px).map_err(|e| e.to_string()),
            ModelChoice::Auto => {
                let all = calibrate::report_all(&self.points, mirror_radius_px);
                match calibrate::choose_auto(&all) {
                    Some(choice) => {
                        self.auto_reason = Some(choice.reason.clone());
                        Ok(choice.chosen)
                    }
                    None => Err("no model fits these points monotonically".into()),
                }
            }
        });
    }

    /// Draws the marks, proposals, ray and draggable centre over the camera image;
    /// `to_screen` maps crop pixels to the screen.
    pub fn draw_overlay(
        &self,
        painter: &egui::Painter,
        session: &Session,
        to_screen: &dyn Fn([f64; 2]) -> Pos2,
        k: f32,
    ) {
        let c = self.centre(session);
        let cs = to_screen(c);
        let accent = Color32::from_rgb(255, 80, 200);
        painter.circle_stroke(cs, 7.0, Stroke::new(2.0, accent));
        painter.line_segment([cs - vec2(12.0, 0.0), cs + vec2(12.0, 0.0)], Stroke::new(1.5, accent));
        painter.line_segment([cs - vec2(0.0, 12.0), cs + vec2(0.0, 12.0)], Stroke::new(1.5, accent));
        // Each mark as a circle of its radius, so a user sees where it falls on every tape.
        for p in &self.points {
            painter.circle_stroke(
                cs,
                p.radius_px as f32 * k,
                Stroke::new(1.0, Color32::from_rgba_unmultiplied(255, 255, 0, 140)),
            );
        }
        if let Some(end) = self.ray_end {
            let (dx, dy) = (end[0] - c[0], end[1] - c[1]);
            let r = dx.hypot(dy).max(1e-9);
            painter.line_segment([cs, to_screen(end)], Stroke::new(1.0, Color32::WHITE));
            for (i, m) in self.proposals.iter().enumerate() {
                let p = to_screen([c[0] + dx / r * m.radius_px, c[1] + dy / r * m.radius_px]);
                let n = vec2(-dy as f32, dx as f32).normalized() * 8.0;
                painter.line_segment([p - n, p + n], Stroke::new(2.5, Color32::from_rgb(255, 160, 0)));
                painter.text(
                    p + n * 1.6,
                    egui::Align2::CENTER_CENTER,
                    format!("{}", i + 1),
                    egui::FontId::monospace(11.0),
                    Color32::WHITE,
                );
            }
        }
    }

    /// Draws the side panel.
    pub fn ui(&mut self, ui: &mut egui::Ui, session: &mut Session, pixels: &RgbImage, scale: f64, frame_number: u64) {
        let (centre, radius) = mirror(session);
        ui.label(RichText::new("Mirror").strong());
        ui.label(format!(
            "centre ({:.1}, {:.1}) px, radius {:.1} px — drag the pink cross to move it",
            centre[0], centre[1], radius
        ));
        if ui.button("Fit mirror circle").on_hover_text("Find the mirror's rim in the image and fit a circle").clicked()
        {
            let guess = [centre[0] * scale, centre[1] * scale];
            match circle::fit_mirror_circle(pixels, guess, radius * scale * 1.15, 180) {
                Some(fit) => {
                    let c = [fit.centre[0] / scale, fit.centre[1] / scale];
                    let r = fit.radius / scale;
                    let edits = vec![
                        ("vision.mirror_centre_px".to_string(), format!("[{:.1}, {:.1}]", c[0], c[1])),
                        ("vision.mirror_radius_px".to_string(), format!("{r:.1}")),
                    ];
                    self.message = Some(match session.edit("mirror circle fit", edits, None) {
                        Ok(()) => (false, format!("circle from {} edge points, RMS {:.2} px", fit.edges, fit.rms_px)),
                        Err(p) => (true, problems_text(&p, "; ")),
                    });
                }
                None => {
                    self.message =
                        Some((true, "no mirror rim found: is the mirror's surround dark in this frame?".into()))
                }
            }
        }
        ui.separator();
        ui.label(RichText::new("Tape marks").strong());
        ui.horizontal(|ui| {
            ui.radio_value(&mut self.tool, Tool::ClickMarks, "Click marks");
            ui.radio_value(&mut self.tool, Tool::DetectAlongRay, "Detect along a ray");
        });
        ui.label(
            RichText::new(match self.tool {
                Tool::ClickMarks => "Click each mark outward along the tape.",
                Tool::DetectAlongRay => "Click the tape's far end: strips between the robot and there are proposed.",
            })
            .weak()
            .small(),
        );
        if self.tool == Tool::DetectAlongRay {
            ui.horizontal(|ui| {
                ui.radio_value(&mut self.polarity, Polarity::Bright, "white strips");
                ui.radio_value(&mut self.polarity, Polarity::Dark, "dark marks on white tape");
            });
        }
        ui.horizontal(|ui| {
            let l = ui.label("first");
            ui.add(egui::DragValue::new(&mut self.first_cm).range(0.0..=500.0).suffix(" cm").speed(0.5))
                .labelled_by(l.id);
            let l = ui.label("step");
            ui.add(egui::DragValue::new(&mut self.step_cm).range(0.1..=100.0).suffix(" cm").speed(0.5))
                .labelled_by(l.id);
            ui.label(format!("next {:.1} cm", self.next_cm()));
        });
        if !self.proposals.is_empty() {
            ui.horizontal(|ui| {
                if ui.button(format!("Accept {} marks", self.proposals.len())).clicked() {
                    self.accept_proposals();
                }
                if ui.button("Discard").clicked() {
                    self.proposals.clear();
                }
            });
        }
        if let Some((err, m)) = &self.message {
            let colour = if *err { Color32::from_rgb(255, 110, 90) } else { Color32::from_rgb(140, 210, 140) };
            ui.label(RichText::new(m).color(colour));
        }
        self.table_ui(ui);
        ui.horizontal(|ui| {
            let l = ui.label("CSV");
            ui.add(egui::TextEdit::singleline(&mut self.csv_path).desired_width(150.0)).labelled_by(l.id);
            if ui.button("Import").clicked() {
                match calibrate::points::load(std::path::Path::new(&self.csv_path)) {
                    Ok(p) => {
                        self.message = Some((false, format!("{} points from {}", p.len(), self.csv_path)));
                        self.points = p;
                        self.fit = None;
                    }
                    Err(e) => self.message = Some((true, e.to_string())),
                }
            }
            if ui.button("Export").clicked() {
                self.message =
                    Some(match calibrate::points::save(std::path::Path::new(&self.csv_path), &self.points) {
                        Ok(()) => (false, format!("wrote {} points to {}", self.points.len(), self.csv_path)),
                        Err(e) => (true, e.to_string()),
                    });
            }
        });
        ui.separator();
        self.fit_ui(ui, session, radius);
        if self.show_preview
            && let Some(Ok(report)) = &self.fit
        {
            ui.separator();
            self.preview_ui(ui, &report.dewarp.clone(), centre, scale, pixels, frame_number);
        }
        ui.separator();
        self.lines_ui(ui, session, pixels, scale);
    }

    /// Whether a calibration from field lines is running.
    pub fn line_job_running(&self) -> bool {
        self.line_job.is_some()
    }

    fn lines_ui(&mut self, ui: &mut egui::Ui, session: &mut Session, pixels: &RgbImage, scale: f64) {
        ui.label(RichText::new("From field lines").strong());
        ui.label(
            RichText::new("Stand the robot at a known pose with only field lines in view; the mirror model and centre are fitted so the line pixels fall on the field's lines.")
                .weak()
                .small(),
        );
        ui.horizontal(|ui| {
            for (i, name) in ["x", "y", "heading"].iter().enumerate() {
                let l = ui.label(*name);
                let suffix = if i == 2 { "°" } else { " cm" };
                ui.add(egui::DragValue::new(&mut self.line_pose[i]).speed(1.0).suffix(suffix)).labelled_by(l.id);
            }
        });
        if let Some(rx) = &self.line_job {
            match rx.try_recv() {
                Ok(r) => {
                    self.line_result = Some(r);
                    self.line_job = None;
                }
                Err(std::sync::mpsc::TryRecvError::Empty) => {
                    ui.horizontal(|ui| {
                        ui.spinner();
                        ui.label("fitting…");
                    });
                    ui.ctx().request_repaint();
                    return;
                }
                Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                    self.line_result = Some(Err("the calibration stopped unexpectedly".into()));
                    self.line_job = None;
                }
            }
        }
        if ui.add_enabled(pixels.width > 0, egui::Button::new("Calibrate from lines")).clicked() {
            let (tx, rx) = std::sync::mpsc::channel();
            let cfg = session.config().clone();
            let pixels = pixels.clone();
            let pose = omicam::coords::Pose {
                x_cm: self.line_pose[0],
                y_cm: self.line_pose[1],
                heading_deg: self.line_pose[2],
            };
            // Seconds of work: off the UI thread.
            std::thread::spawn(move || {
                let _ = tx.send(calibrate_from_lines(cfg, &pixels, scale, pose));
            });
            self.line_job = Some(rx);
        }
        let Some(result) = &self.line_result else { return };
        match result {
            Err(e) => {
                ui.label(RichText::new(e).color(Color32::from_rgb(255, 110, 90)));
            }
            Ok(r) => {
                ui.label(
                    RichText::new(format!(
                        "{} of {} line crossings within 3 cm of a line; RMS {:.2} cm, median {:.2} cm",
                        r.inliers, r.points, r.rms_cm, r.median_cm
                    ))
                    .monospace(),
                );
                ui.label(format!(
                    "centre ({:.1}, {:.1}) px ({:+.1}, {:+.1}); lines seen {:.0}-{:.0} px: the model holds there only",
                    r.centre_px[0],
                    r.centre_px[1],
                    r.centre_offset_px[0],
                    r.centre_offset_px[1],
                    r.radius_range_px[0],
                    r.radius_range_px[1]
                ));
                let r = r.clone();
                if ui.button("Apply line calibration").clicked() {
                    let edits = vec![
                        ("vision.dewarp".to_string(), calibrate::snippet::inline_table(&r.model)),
                        (
                            "vision.mirror_centre_px".to_string(),
                            format!("[{:.2}, {:.2}]", r.centre_px[0], r.centre_px[1]),
                        ),
                    ];
                    self.message = Some(match session.edit("calibration from lines", edits, None) {
                        Ok(()) => (false, "line calibration applied; Save keeps it".into()),
                        Err(p) => (true, problems_text(&p, "; ")),
                    });
                }
            }
        }
    }

    fn table_ui(&mut self, ui: &mut egui::Ui) {
        let mut remove = None;
        let mut changed = false;
        egui::ScrollArea::vertical().id_salt("marks").max_height(150.0).show(ui, |ui| {
            egui::Grid::new("marks grid").num_columns(4).striped(true).show(ui, |ui| {
                ui.label(RichText::new("#").weak());
                ui.label(RichText::new("Pixel dist").weak());
                ui.label(RichText::new("Real dist").weak());
                ui.label("");
                ui.end_row();
                for (i, p) in self.points.iter_mut().enumerate() {
                    ui.label(format!("{}", i + 1));
                    changed |= ui
                        .add(egui::DragValue::new(&mut p.radius_px).speed(0.1).max_decimals(2).suffix(" px"))
                        .changed();
                    changed |= ui
                        .add(egui::DragValue::new(&mut p.distance_cm).speed(0.1).max_decimals(2).suffix(" cm"))
                        .changed();
                    if ui.small_button("Delete").clicked() {
                        remove = Some(i);
                    }
                    ui.end_row();
                }
            });
        });
        if let Some(i) = remove {
            self.points.remove(i);
            changed = true;
        }
        if changed {
            self.fit = None;
        }
        if self.points.is_empty() {
            ui.label(RichText::new("no points yet").weak());
        } else if ui.small_button("Clear all").clicked() {
            self.points.clear();
            self.fit = None;
        }
    }

    fn fit_ui(&mut self, ui: &mut egui::Ui, session: &mut Session, mirror_radius: f64) {
        ui.horizontal(|ui| {
            let l = ui.label("Model");
            egui::ComboBox::from_id_salt("model")
                .selected_text(model_name(self.model))
                .show_ui(ui, |ui| {
                    for k in calibrate::ALL_KINDS {
                        ui.selectable_value(&mut self.model, ModelChoice::Kind(k), k.to_string());
                    }
                    ui.selectable_value(&mut self.model, ModelChoice::Auto, "auto");
                })
                .response
                .labelled_by(l.id);
            if ui.add_enabled(!self.points.is_empty(), egui::Button::new("Fit")).clicked() {
                self.run_fit(mirror_radius);
            }
        });
        let Some(fit) = &self.fit else { return };
        let report = match fit {
            Ok(r) => r.clone(),
            Err(e) => {
                ui.label(RichText::new(e).color(Color32::from_rgb(255, 110, 90)));
                return;
            }
        };
        if let Some(why) = &self.auto_reason {
            ui.label(RichText::new(why).small());
        }
        let loo = report.loo_rmse.map_or("n/a".into(), |v| format!("{v:.2} cm"));
        ui.label(
            RichText::new(format!(
                "{}: R² {:.5}  RMSE {:.2} cm  max {:.2} cm  LOO {loo}",
                report.model, report.r2, report.rmse, report.max_residual
            ))
            .monospace(),
        );
        let mono = if report.monotonic {
            "monotonic over the mirror".to_string()
        } else {
            format!("NOT monotonic: stops increasing at {:.0} px", report.not_increasing_at_px.unwrap_or(0.0))
        };
        ui.label(format!(
            "points cover {:.0}-{:.0} px; {mono}; {:.0} cm at the mirror edge ({:.0} px, extrapolated)",
            report.range_px[0], report.range_px[1], report.edge_cm, report.mirror_radius_px
        ));
        ui.label(RichText::new(calibrate::snippet::config_line(&report.dewarp)).monospace().small());
        self.plots_ui(ui, &report);
        ui.horizontal(|ui| {
            if ui.button("Apply").on_hover_text("Put the model in force on the robot now").clicked() {
                let edit = vec![("vision.dewarp".to_string(), calibrate::snippet::inline_table(&report.dewarp))];
                self.message = Some(match session.edit(&format!("dewarp {}", report.model), edit, None) {
                    Ok(()) => (false, format!("{} applied; Save keeps it", report.model)),
                    Err(p) => (true, problems_text(&p, "; ")),
                });
            }
            ui.checkbox(&mut self.show_preview, "Dewarped preview");
        });
    }

    fn plots_ui(&self, ui: &mut egui::Ui, report: &FitReport) {
        let model = &report.dewarp;
        let max_r = report.mirror_radius_px.max(report.range_px[1]);
        let curve = |lo: f64, hi: f64| -> Vec<[f64; 2]> {
            let n = 120;
            (0..=n).map(|i| lo + (hi - lo) * f64::from(i) / f64::from(n)).map(|r| [r, model.distance_cm(r)]).collect()
        };
        let pts: Vec<[f64; 2]> = self.points.iter().map(|p| [p.radius_px, p.distance_cm]).collect();
        let res: Vec<[f64; 2]> =
            self.points.iter().map(|p| [p.radius_px, model.distance_cm(p.radius_px) - p.distance_cm]).collect();
        let top = pts.iter().map(|p| p[1]).fold(0.0, f64::max) * 1.6 + 10.0;
        Plot::new("dewarp curve")
            .height(170.0)
            .legend(Legend::default())
            .x_axis_label("pixel radius")
            .y_axis_label("cm")
            .include_y(0.0)
            .include_y(top)
            .show(ui, |p| {
                p.line(
                    Line::new("fit", curve(report.range_px[0], report.range_px[1]))
                        .color(Color32::from_rgb(90, 200, 255))
                        .width(2.0),
                );
                let extrap = Color32::from_rgb(255, 150, 80);
                p.line(
                    Line::new("extrapolated", curve(0.0, report.range_px[0]))
                        .color(extrap)
                        .style(LineStyle::dashed_loose()),
                );
                let far: Vec<[f64; 2]> = curve(report.range_px[1], max_r).into_iter().filter(|q| q[1] <= top).collect();
                p.line(Line::new("extrapolated", far).color(extrap).style(LineStyle::dashed_loose()));
                p.points(Points::new("marks", pts).radius(3.5).color(Color32::YELLOW));
            });
        Plot::new("dewarp residuals").height(90.0).x_axis_label("pixel radius").y_axis_label("residual cm").show(
            ui,
            |p| {
                p.points(Points::new("residual", res).radius(3.0).color(Color32::from_rgb(255, 110, 90)));
                p.hline(egui_plot::HLine::new("zero", 0.0).color(Color32::GRAY));
            },
        );
    }

    fn preview_ui(
        &mut self,
        ui: &mut egui::Ui,
        model: &DewarpModel,
        centre: [f64; 2],
        scale: f64,
        pixels: &RgbImage,
        frame: u64,
    ) {
        ui.label(RichText::new("Dewarped (top-down, forward up, 10 cm grid)").strong());
        let key = (frame, format!("{model:?}{centre:?}"));
        if self.preview_of.as_ref() != Some(&key) && pixels.width > 0 {
            let img = dewarped_preview(pixels, model, [centre[0] * scale, centre[1] * scale], scale);
            match &mut self.preview {
                Some(t) => t.set(img, TextureOptions::LINEAR),
                None => self.preview = Some(ui.ctx().load_texture("dewarped", img, TextureOptions::LINEAR)),
            }
            self.preview_of = Some(key);
        }
        let Some(tex) = &self.preview else { return };
        let side = ui.available_width().min(360.0);
        let (rect, _) = ui.allocate_exact_size(vec2(side, side), egui::Sense::hover());
        let painter = ui.painter_at(rect);
        painter.image(
            tex.id(),
            rect,
            egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
            Color32::WHITE,
        );
        let per_cm = side / PREVIEW_CM as f32;
        for i in 0..=(PREVIEW_CM / 10) {
            let t = i as f32 * 10.0 * per_cm;
            let strong = i % 5 == 0;
            let stroke =
                Stroke::new(if strong { 1.0 } else { 0.5 }, Color32::from_white_alpha(if strong { 110 } else { 50 }));
            painter.line_segment([rect.min + vec2(t, 0.0), rect.min + vec2(t, side)], stroke);
            painter.line_segment([rect.min + vec2(0.0, t), rect.min + vec2(side, t)], stroke);
        }
        painter.circle_filled(rect.center(), 3.0, Color32::from_rgb(255, 80, 200));
    }
}

/// Calibrates the mirror from the field lines in `pixels` (the streamed crop, `scale` times the
/// crop's size) seen from `pose`, with the running config's classes, mirror and field.
pub fn calibrate_from_lines(
    mut cfg: omicam::config::Config,
    pixels: &RgbImage,
    scale: f64,
    pose: omicam::coords::Pose,
) -> Result<AutoResult, String> {
    if (scale - 1.0).abs() > 1e-6 {
        return Err("set the stream scale to 1 (full resolution) to calibrate from lines".into());
    }
    // The streamed image is already cropped and flipped: process it whole.
    cfg.vision.crop = omicam::frame::CropRect { x: 0, y: 0, width: pixels.width, height: pixels.height };
    cfg.vision.flip_horizontal = false;
    cfg.vision.flip_vertical = false;
    let field = omicam::field::FieldModel::preset_or_file(&cfg.localisation.field)
        .map_err(|e| format!("localisation.field `{}`: {e}", cfg.localisation.field))?;
    let input = omicam::core::FrameInput::new(pixels.clone(), 1, 0);
    let out = omicam::core::Pipeline::vision_only(&cfg).map_err(|e| e.to_string())?.step(&input).vision;
    auto::calibrate_frame(&(&cfg.vision).into(), &out, &field, pose).map_err(|e| e.to_string())
}

/// The floor around the robot as `model` maps it: [`PREVIEW_CM`] cm square at 1 cm per pixel,
/// forward up, left to the left; black where the model does not reach or the image ends.
pub fn dewarped_preview(pixels: &RgbImage, model: &DewarpModel, centre_img: [f64; 2], scale: f64) -> ColorImage {
    // Distance -> radius by a table of the model every 0.25 px (the model is increasing where it
    // is usable), instead of a bisection per output pixel.
    let max_r = (f64::from(pixels.width.max(pixels.height)) / scale).max(1.0);
    let radii: Vec<f64> = (0..=(max_r * 4.0) as usize).map(|i| i as f64 / 4.0).collect();
    let dist: Vec<f64> = radii.iter().map(|&r| model.distance_cm(r)).collect();
    let radius_of = |d: f64| -> Option<f64> {
        let i = dist.partition_point(|&x| x < d);
        if i == 0 || i >= dist.len() || dist[i].partial_cmp(&dist[i - 1]) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        let t = (d - dist[i - 1]) / (dist[i] - dist[i - 1]);
        Some(radii[i - 1] + t * (radii[i] - radii[i - 1]))
    };
    let n = PREVIEW_CM;
    let half = n as f64 / 2.0;
    let mut out = ColorImage::filled([n, n], Color32::BLACK);
    for v in 0..n {
        for u in 0..n {
            let forward = half - (v as f64 + 0.5);
            let left = half - (u as f64 + 0.5);
            let d = forward.hypot(left);
            let Some(r) = radius_of(d) else { continue };
            let (dx, dy) = coords::image_from_robot_direction(forward, left, r * scale);
            // The nearest pixel: centres are at whole coordinates.
            let (x, y) = ((centre_img[0] + dx).round(), (centre_img[1] + dy).round());
            if x >= 0.0 && y >= 0.0 && (x as u32) < pixels.width && (y as u32) < pixels.height {
                let p = pixels.pixel(x as u32, y as u32);
                out.pixels[v * n + u] = Color32::from_rgb(p[0], p[1], p[2]);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mark_clicked_late_is_inserted_and_the_marks_renumbered() {
        let mut v = CalibrationView {
            points: vec![
                CalPoint { radius_px: 100.0, distance_cm: 5.0 },
                CalPoint { radius_px: 160.0, distance_cm: 10.0 },
            ],
            ..Default::default()
        };
        let cfg = omicam::config::Config::default();
        let welcome = omicam_protocol::pb::Welcome {
            config_toml: omicam::config::DEFAULT_CONFIG_TOML.into(),
            ..Default::default()
        };
        let session = Session::new(&welcome).unwrap();
        let c = cfg.vision.mirror_centre_px;
        v.click(&session, [c[0] + 130.0, c[1]], &RgbImage::new(0, 0), 1.0);
        let d: Vec<f64> = v.points.iter().map(|p| p.distance_cm).collect();
        assert_eq!(d, [5.0, 10.0, 15.0]);
        assert!((v.points[1].radius_px - 130.0).abs() < 1e-9);
    }

    #[test]
    fn clicked_marks_get_the_next_distance_and_are_kept_outward() {
        let mut v = CalibrationView::default();
        assert_eq!(v.next_cm(), 5.0);
        v.add_mark(100.0);
        assert_eq!(v.next_cm(), 10.0);
        v.add_mark(160.0);
        // A skipped mark clicked late goes between, and the marks are renumbered outward.
        v.add_mark(130.0);
        let marks: Vec<(f64, f64)> = v.points.iter().map(|p| (p.radius_px, p.distance_cm)).collect();
        assert_eq!(marks, [(100.0, 5.0), (130.0, 10.0), (160.0, 15.0)]);
        assert!(v.message.as_ref().is_some_and(|(error, m)| !error && m.contains("renumbered")), "{:?}", v.message);
        // Distances typed by hand are not renumbered: a mark inside them is put in order and
        // the user is asked to check it.
        v.points[2].distance_cm = 17.0;
        v.add_mark(115.0);
        let radii: Vec<f64> = v.points.iter().map(|p| p.radius_px).collect();
        assert_eq!(radii, [100.0, 115.0, 130.0, 160.0]);
        assert_eq!(v.points[3].distance_cm, 17.0, "a typed distance is kept");
        assert!(v.message.as_ref().is_some_and(|(error, _)| *error), "{:?}", v.message);
        v.step_cm = 2.5;
        assert_eq!(v.next_cm(), 19.5);
    }

    #[test]
    fn the_preview_puts_a_pixel_where_the_model_says() {
        // A linear mirror: 1 px per cm; a white dot 40 px right of the centre is 40 cm to the
        // robot's right, so 40 preview pixels right of the middle.
        let mut img = RgbImage::new(300, 300);
        let (cx, cy) = (150.0, 150.0);
        for dy in 0..3 {
            for dx in 0..3 {
                let i = (((149 + dy) * 300 + 189 + dx) * 3) as usize;
                img.data[i..i + 3].copy_from_slice(&[255, 255, 255]);
            }
        }
        let model = DewarpModel::Polynomial { coefficients: vec![0.0, 1.0] };
        let out = dewarped_preview(&img, &model, [cx, cy], 1.0);
        let mid = PREVIEW_CM / 2;
        assert_eq!(out.pixels[mid * PREVIEW_CM + mid + 40], Color32::WHITE);
        assert_eq!(out.pixels[mid * PREVIEW_CM + mid - 40], Color32::BLACK, "not mirrored");
    }
}
