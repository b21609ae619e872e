//! The Camera tab: what the camera is and does now (exposure, gain, white balance, the floor's
//! brightness against the controller's target), the `[camera]` settings as sliders, and the
//! device's own controls (a V4L2 camera's, with the ranges it reports) set through
//! `camera.controls`. Every change is a [`Session::edit`], so it is checked, undoable, live and
//! kept by Save and by venue profiles like any other key.

use egui::{Color32, RichText};
use omicam_protocol::pb;

use crate::tuning::{Session, problems_text};

/// UI state of the Camera tab.
#[derive(Default)]
pub struct CameraControlsView {
    next_gesture: u64,
    drag_gesture: Option<u64>,
    message: Option<String>,
}

/// One slider's edit: the key, its new value as TOML, and the undo label.
type Edit = (String, String, String);

impl CameraControlsView {
    /// Draws the tab; `state` is the newest frame's camera state.
    pub fn ui(&mut self, ui: &mut egui::Ui, s: &mut Session, state: Option<&pb::CameraState>) {
        let default_state = pb::CameraState::default();
        let st = state.unwrap_or(&default_state);
        self.status_ui(ui, st);
        ui.separator();
        let mut edit: Option<(Edit, bool)> = None;
        ui.label(RichText::new("Settings").strong()).on_hover_text("The [camera] section of the config");
        self.settings_ui(ui, s, &mut edit);
        ui.separator();
        self.device_ui(ui, s, st, &mut edit);
        if let Some(((key, value, label), dragged)) = edit {
            if !dragged {
                self.drag_gesture = None;
            }
            let gesture = if dragged { self.drag_gesture } else { None };
            self.message = s.edit(&label, vec![(key, value)], gesture).err().map(|p| problems_text(&p, "\n"));
        }
        if let Some(m) = &self.message {
            ui.label(RichText::new(m).color(Color32::from_rgb(255, 110, 90)));
        }
    }

    fn status_ui(&self, ui: &mut egui::Ui, st: &pb::CameraState) {
        ui.label(RichText::new(if st.source.is_empty() { "Camera" } else { st.source.as_str() }).strong());
        egui::Grid::new("camera state").num_columns(2).show(ui, |ui| {
            ui.label("Exposure");
            ui.label(format!("{:.2} × nominal", st.exposure));
            ui.end_row();
            ui.label("Gain");
            ui.label(format!("{:.2}", st.gain));
            ui.end_row();
            ui.label("White balance");
            ui.label(if st.white_balance_k > 0.0 {
                format!("{:.0} K", st.white_balance_k)
            } else {
                "automatic".into()
            });
            ui.end_row();
            ui.label("Floor brightness").on_hover_text("Mean luma (BT.601) of the carpet inside the mirror");
            let target = if st.target_y > 0.0 { format!(" (target {:.0})", st.target_y) } else { String::new() };
            ui.label(format!("{:.0}{target}", st.mean_y));
            ui.end_row();
            ui.label("Exposure controller");
            let (text, colour) = match (st.auto_exposure, st.saturated, st.settled) {
                (false, _, _) => ("off", Color32::GRAY),
                (true, true, _) => ("at its limit, still off target", Color32::from_rgb(255, 190, 60)),
                (true, false, true) => ("settled", Color32::from_rgb(140, 210, 140)),
                (true, false, false) => ("adjusting", Color32::from_rgb(90, 200, 255)),
            };
            ui.label(RichText::new(text).color(colour));
            ui.end_row();
        });
        if !st.error.is_empty() {
            ui.label(RichText::new(&st.error).color(Color32::from_rgb(255, 190, 60)).small());
        }
    }

    /// Shows a slider; `Some(dragging)` when it changed the value.
    fn slider(&mut self, ui: &mut egui::Ui, slider: egui::Slider<'_>) -> Option<bool> {
        let r = ui.add(slider.update_while_editing(false));
        if r.drag_started() {
            self.next_gesture += 1;
            self.drag_gesture = Some(self.next_gesture);
        }
        let changed = r.changed().then(|| r.dragged());
        if r.drag_stopped() {
            self.drag_gesture = None;
        }
        changed
    }

    fn settings_ui(&mut self, ui: &mut egui::Ui, s: &Session, edit: &mut Option<(Edit, bool)>) {
        let c = s.config().camera.clone();
        let mut auto = c.auto_exposure;
        if ui
            .checkbox(&mut auto, "Automatic exposure")
            .on_hover_text("Hold the floor's brightness by setting the exposure every frame")
            .changed()
        {
            *edit = Some((("camera.auto_exposure".into(), auto.to_string(), "automatic exposure".into()), false));
        }
        let mut exposure = c.exposure;
        let name = if auto { "exposure (start)" } else { "exposure" };
        let slider = egui::Slider::new(&mut exposure, 0.05..=20.0).logarithmic(true).text(name).max_decimals(2);
        if let Some(dragged) = self.slider(ui, slider) {
            *edit = Some((
                ("camera.exposure".to_string(), format!("{exposure:.3}"), "camera.exposure".to_string()),
                dragged,
            ));
        }
        let mut gain = c.gain;
        let slider = egui::Slider::new(&mut gain, 1.0..=16.0).logarithmic(true).text("gain").max_decimals(2);
        if let Some(dragged) = self.slider(ui, slider) {
            *edit = Some((("camera.gain".to_string(), format!("{gain:.3}"), "camera.gain".to_string()), dragged));
        }
        ui.horizontal(|ui| {
            let mut awb = c.white_balance_k == 0.0;
            if ui.checkbox(&mut awb, "auto white balance").changed() {
                let v = if awb { "0.0".to_string() } else { "5500.0".to_string() };
                *edit = Some((("camera.white_balance_k".into(), v, "white balance".into()), false));
            }
            if !awb {
                let mut k = c.white_balance_k;
                let slider = egui::Slider::new(&mut k, 2000.0..=10000.0).step_by(50.0).suffix(" K");
                if let Some(dragged) = self.slider(ui, slider) {
                    *edit = Some((
                        (
                            "camera.white_balance_k".to_string(),
                            format!("{k:.0}.0"),
                            "camera.white_balance_k".to_string(),
                        ),
                        dragged,
                    ));
                }
            }
        });
        if auto {
            ui.horizontal(|ui| {
                let mut first = c.target_y == 0.0;
                if ui
                    .checkbox(&mut first, "hold the first frame's")
                    .on_hover_text("Target the floor's brightness as it is when the controller starts")
                    .changed()
                {
                    let v = if first { "0.0".to_string() } else { "110.0".to_string() };
                    *edit = Some((("camera.target_y".into(), v, "exposure target".into()), false));
                }
                if !first {
                    let mut t = c.target_y;
                    let slider = egui::Slider::new(&mut t, 20.0..=235.0).step_by(1.0).text("target");
                    if let Some(dragged) = self.slider(ui, slider) {
                        *edit = Some((
                            ("camera.target_y".to_string(), format!("{t:.0}.0"), "camera.target_y".to_string()),
                            dragged,
                        ));
                    }
                }
            });
            let (mut lo, mut hi) = (c.exposure_min, c.exposure_max);
            let slider = egui::Slider::new(&mut lo, 0.05..=c.exposure_max).logarithmic(true).text("lowest");
            if let Some(dragged) = self.slider(ui, slider) {
                *edit = Some((
                    ("camera.exposure_min".to_string(), format!("{lo:.3}"), "camera.exposure_min".to_string()),
                    dragged,
                ));
            }
            let slider = egui::Slider::new(&mut hi, c.exposure_min..=20.0).logarithmic(true).text("highest");
            if let Some(dragged) = self.slider(ui, slider) {
                *edit = Some((
                    ("camera.exposure_max".to_string(), format!("{hi:.3}"), "camera.exposure_max".to_string()),
                    dragged,
                ));
            }
        }
    }

    fn device_ui(&mut self, ui: &mut egui::Ui, s: &Session, st: &pb::CameraState, edit: &mut Option<(Edit, bool)>) {
        ui.label(RichText::new("Device controls").strong())
            .on_hover_text("The camera's own controls, set through camera.controls (omicam cameras lists them)");
        if st.controls.is_empty() {
            let what = if st.source.is_empty() { "this source" } else { st.source.as_str() };
            ui.label(
                RichText::new(format!(
                    "{what} has no device controls: a V4L2 camera (--source v4l2:/dev/videoN) lists its own here"
                ))
                .weak(),
            );
            return;
        }
        let set = s.config().camera.controls.clone();
        egui::Grid::new("device controls").num_columns(3).striped(true).show(ui, |ui| {
            for c in st.controls.iter().filter(|c| c.kind != "button") {
                let configured = set.get(&c.key).copied();
                let mut v = configured.unwrap_or(c.value);
                let label = ui.label(if configured.is_some() {
                    RichText::new(&c.name).strong()
                } else {
                    RichText::new(&c.name)
                });
                label.on_hover_text(format!(
                    "camera.controls.{} — {} to {}, default {}{}",
                    c.key,
                    c.min,
                    c.max,
                    c.default_value,
                    if c.inactive { " (inactive now)" } else { "" }
                ));
                let key = format!("camera.controls.{}", c.key);
                match c.kind.as_str() {
                    "bool" => {
                        let mut on = v != 0;
                        if ui.checkbox(&mut on, "").changed() {
                            *edit = Some(((key.clone(), i64::from(on).to_string(), c.key.clone()), false));
                        }
                    }
                    "menu" | "int_menu" => {
                        let shown = c
                            .menu_values
                            .iter()
                            .position(|&m| m == v)
                            .and_then(|i| c.menu_names.get(i).cloned())
                            .unwrap_or_else(|| v.to_string());
                        egui::ComboBox::from_id_salt(&c.key).selected_text(shown).show_ui(ui, |ui| {
                            for (value, name) in c.menu_values.iter().zip(&c.menu_names) {
                                if ui.selectable_label(*value == v, name).clicked() {
                                    *edit = Some(((key.clone(), value.to_string(), c.key.clone()), false));
                                }
                            }
                        });
                    }
                    _ => {
                        let step = c.step.max(1) as f64;
                        let ui_enabled = !c.inactive || configured.is_some();
                        ui.add_enabled_ui(ui_enabled, |ui| {
                            let slider = egui::Slider::new(&mut v, c.min..=c.max.max(c.min)).step_by(step);
                            if let Some(dragged) = self.slider(ui, slider) {
                                *edit = Some(((key.clone(), v.to_string(), c.key.clone()), dragged));
                            }
                        });
                    }
                }
                if configured.is_some()
                    && ui.small_button("default").on_hover_text("Set the driver's default").clicked()
                {
                    *edit = Some(((key, c.default_value.to_string(), c.key.clone()), false));
                }
                ui.end_row();
            }
        });
    }
}
