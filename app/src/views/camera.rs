//! The camera view: the live frame with per-class mask overlays, detections, the mirror circle,
//! robot mask and crop; zoom and pan; and sampling gestures for the threshold editor.
//!
//! Gestures (the threshold editor acts on them): hover reads a pixel, Shift-click adds its
//! colour to the selected class, Alt-click removes it, a primary drag selects a region to fit a
//! box to; scroll zooms about the pointer, a secondary or middle drag pans, a double-click
//! fits the frame again.

use std::collections::BTreeMap;
use std::sync::Arc;

use egui::{Color32, Pos2, Rect, Stroke, StrokeKind, TextureHandle, TextureOptions, Vec2, pos2, vec2};
use omicam::frame::RgbImage;
use omicam_protocol::pb;

use crate::connection::DecodedFrame;

/// What the view shows of the newest frame (plain data, extracted from a `DecodedFrame`).
#[derive(Default)]
struct Shown {
    frame_number: u64,
    size: [usize; 2],
    detections: Vec<pb::Detection>,
    stats: pb::Stats,
    mirror: [f32; 3],
    latency_ms: f64,
    scale: f32,
    crop: (pb::Rect, [u32; 2]),
}

/// How one class's mask is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MaskStyle {
    /// Drawn at all.
    pub visible: bool,
    /// Opacity 0-1.
    pub opacity: f32,
}

impl Default for MaskStyle {
    fn default() -> Self {
        Self { visible: true, opacity: 0.6 }
    }
}

/// A sampling gesture on the image, in image pixels (of the streamed image).
#[derive(Debug, Clone, PartialEq)]
pub enum Sample {
    /// Shift-click: add this pixel's colour to the selected class.
    Add([u32; 2]),
    /// Alt-click: remove this pixel's colour from the selected class.
    Remove([u32; 2]),
    /// A dragged rectangle, `[x0, y0, x1, y1]` inclusive-exclusive.
    Region([u32; 4]),
    /// A plain click (calibration mode), sub-pixel.
    Click([f64; 2]),
    /// The mirror centre dragged here (calibration mode), sub-pixel; `done` on release.
    MoveCentre([f64; 2], bool),
}

/// UI state of the camera view; owns the textures it updates in place.
pub struct CameraView {
    frame_texture: Option<TextureHandle>,
    mask_textures: Vec<(u32, TextureHandle)>,
    shown: Shown,
    pixels: Arc<RgbImage>,
    /// Draw the camera image (off: masks on black).
    pub show_frame: bool,
    /// Draw class masks over the frame.
    pub show_masks: bool,
    /// Per-class mask style by class id.
    pub mask_styles: BTreeMap<u32, MaskStyle>,
    /// Draw detections.
    pub show_detections: bool,
    /// Another run's detections of the frame on screen, drawn dashed in white over this run's
    /// (a replay's recorded A under the live B).
    pub reference: Vec<pb::Detection>,
    /// Keep the shown frame's mask images (besides their textures), for saving the frame as a
    /// picture; off unless reviewing, since it copies every mask of every frame.
    pub keep_masks: bool,
    kept_masks: Vec<(u32, egui::ColorImage)>,
    /// Draw the mirror circle and centre.
    pub show_mirror: bool,
    /// Draw the robot mask circle (radius from the config).
    pub show_robot_mask: bool,
    /// Draw the crop outline and its place in the source frame.
    pub show_crop: bool,
    /// Zoom relative to fitting the frame (1 = fit).
    pub zoom: f32,
    /// Pan in screen points.
    pub pan: Vec2,
    /// The pixel under the pointer and its colour.
    pub hovered: Option<([u32; 2], [u8; 3])>,
    /// The region being dragged, in image pixels.
    dragging: Option<Pos2>,
    /// The last region selected, drawn until the next one.
    pub region: Option<[u32; 4]>,
    /// Frames shown since connecting.
    pub frames_shown: u64,
    /// Where the image was last drawn and its points per image pixel.
    placed: Option<(Rect, f32)>,
    /// Calibration mode: a plain click is a mark, dragging the mirror centre moves it.
    pub calibrating: bool,
    dragging_centre: bool,
}

impl Default for CameraView {
    fn default() -> Self {
        Self::new()
    }
}

impl CameraView {
    /// A view with the frame, masks, detections and mirror on.
    pub fn new() -> Self {
        Self {
            frame_texture: None,
            mask_textures: Vec::new(),
            shown: Shown::default(),
            pixels: Arc::new(RgbImage::new(0, 0)),
            show_frame: true,
            show_masks: true,
            mask_styles: BTreeMap::new(),
            show_detections: true,
            reference: Vec::new(),
            keep_masks: false,
            kept_masks: Vec::new(),
            show_mirror: true,
            show_robot_mask: false,
            show_crop: false,
            zoom: 1.0,
            pan: Vec2::ZERO,
            hovered: None,
            dragging: None,
            region: None,
            frames_shown: 0,
            placed: None,
            calibrating: false,
            dragging_centre: false,
        }
    }

    /// Newest frame number shown (0 before the first).
    pub fn frame_number(&self) -> u64 {
        self.shown.frame_number
    }

    /// The pixels of the frame on screen (for sampling), shared, not copied.
    pub fn pixels(&self) -> Arc<RgbImage> {
        self.pixels.clone()
    }

    /// Detections of the frame on screen.
    pub fn detections(&self) -> &[pb::Detection] {
        &self.shown.detections
    }

    /// Where a point in crop pixels was last drawn on screen, and screen points per crop pixel.
    pub fn crop_to_screen(&self, crop: [f64; 2]) -> Option<(Pos2, f32)> {
        let (rect, k) = self.placed?;
        let s = self.shown.scale.max(1e-3) * k;
        // Pixel centres are at whole coordinates; on screen pixel i spans [i, i + 1).
        Some((rect.min + vec2(crop[0] as f32 * s + 0.5 * k, crop[1] as f32 * s + 0.5 * k), s))
    }

    /// Where image pixel `px`'s centre was last drawn on screen.
    pub fn screen_pos(&self, px: [u32; 2]) -> Option<Pos2> {
        let (rect, k) = self.placed?;
        Some(rect.min + vec2(px[0] as f32 + 0.5, px[1] as f32 + 0.5) * k)
    }

    /// Scale of the streamed image relative to the crop.
    pub fn scale(&self) -> f32 {
        self.shown.scale
    }

    /// Uploads a new frame into the view's textures (one texture per image, updated in place).
    pub fn set_frame(&mut self, ctx: &egui::Context, f: DecodedFrame) {
        let size = f.image.size;
        match &mut self.frame_texture {
            Some(t) => t.set(f.image, TextureOptions::LINEAR),
            None => self.frame_texture = Some(ctx.load_texture("camera-frame", f.image, TextureOptions::LINEAR)),
        }
        self.mask_textures.retain(|(id, _)| f.masks.iter().any(|(m, _)| m == id));
        self.kept_masks = if self.keep_masks { f.masks.clone() } else { Vec::new() };
        for (id, img) in f.masks {
            self.mask_styles.entry(id).or_default();
            match self.mask_textures.iter_mut().find(|(m, _)| *m == id) {
                Some((_, t)) => t.set(img, TextureOptions::NEAREST),
                None => {
                    self.mask_textures.push((id, ctx.load_texture(format!("mask-{id}"), img, TextureOptions::NEAREST)))
                }
            }
        }
        self.pixels = f.rgb;
        self.shown = Shown {
            frame_number: f.frame_number,
            size,
            detections: f.detections,
            stats: f.stats,
            mirror: f.mirror,
            latency_ms: f.latency_ms,
            scale: f.scale,
            crop: f.crop,
        };
        self.frames_shown += 1;
    }

    /// Set pixels of each kept mask (see `keep_masks`), by class id.
    pub fn mask_pixels(&self) -> Vec<(u32, usize)> {
        self.kept_masks.iter().map(|(id, m)| (*id, m.pixels.iter().filter(|c| c.a() > 0).count())).collect()
    }

    /// The frame on screen as a picture: the image with the visible masks at their opacity and
    /// the detections' boxes (this run's in their class colours, the reference's in white), at
    /// the streamed image's size.
    pub fn composite(&self, classes: &[pb::ClassInfo]) -> Option<RgbImage> {
        let mut out = (*self.pixels).clone();
        let (w, h) = (out.width as usize, out.height as usize);
        if w == 0 || h == 0 {
            return None;
        }
        if self.show_masks {
            for (id, mask) in &self.kept_masks {
                let style = self.mask_styles.get(id).copied().unwrap_or_default();
                if !style.visible || mask.size != [w, h] {
                    continue;
                }
                let a = style.opacity.clamp(0.0, 1.0);
                for (px, m) in out.data.chunks_exact_mut(3).zip(&mask.pixels) {
                    if m.a() > 0 {
                        for (c, v) in px.iter_mut().zip([m.r(), m.g(), m.b()]) {
                            *c = (f32::from(*c) * (1.0 - a) + f32::from(v) * a) as u8;
                        }
                    }
                }
            }
        }
        let k = self.shown.scale.max(1e-3);
        let mut rect = |b: &pb::Rect, rgb: [u8; 3]| {
            let x0 = ((b.x as f32 * k) as usize).min(w - 1);
            let y0 = ((b.y as f32 * k) as usize).min(h - 1);
            let x1 = (((b.x + b.width) as f32 * k) as usize).min(w - 1);
            let y1 = (((b.y + b.height) as f32 * k) as usize).min(h - 1);
            let mut put = |x: usize, y: usize| out.data[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&rgb);
            for x in x0..=x1 {
                put(x, y0);
                put(x, y1);
            }
            for y in y0..=y1 {
                put(x0, y);
                put(x1, y);
            }
        };
        if self.show_detections {
            for d in self.shown.detections.iter().filter(|d| d.rank == 0 && d.visible) {
                let c = classes.iter().find(|c| c.id == d.class_id).map_or(0xFF_FF_FF, |c| c.rgb);
                if let Some(b) = &d.bbox {
                    rect(b, [(c >> 16) as u8, (c >> 8) as u8, c as u8]);
                }
            }
            for d in self.reference.iter().filter(|d| d.rank == 0) {
                if let Some(b) = &d.bbox {
                    rect(b, [255, 255, 255]);
                }
            }
        }
        Some(out)
    }

    /// Latency of the frame on screen, ms.
    pub fn latency_ms(&self) -> f64 {
        self.shown.latency_ms
    }

    /// Server-side stats of the frame on screen.
    pub fn server_stats(&self) -> &pb::Stats {
        &self.shown.stats
    }

    /// Overlay toggles and per-class mask styles, for the toolbar's Overlays menu.
    pub fn overlays_ui(&mut self, ui: &mut egui::Ui, classes: &[pb::ClassInfo]) {
        ui.checkbox(&mut self.show_frame, "Camera image");
        ui.checkbox(&mut self.show_masks, "Masks");
        ui.indent("mask styles", |ui| {
            for (id, style) in self.mask_styles.iter_mut() {
                let name = classes.iter().find(|c| c.id == *id).map_or("?", |c| c.name.as_str());
                ui.horizontal(|ui| {
                    ui.add_enabled(self.show_masks, egui::Checkbox::new(&mut style.visible, name));
                    ui.add_enabled(
                        self.show_masks && style.visible,
                        egui::Slider::new(&mut style.opacity, 0.0..=1.0).show_value(false),
                    )
                    .on_hover_text(format!("{name} mask opacity"));
                });
            }
        });
        ui.checkbox(&mut self.show_detections, "Detections");
        ui.checkbox(&mut self.show_mirror, "Mirror circle");
        ui.checkbox(&mut self.show_robot_mask, "Robot mask");
        ui.checkbox(&mut self.show_crop, "Crop");
        if ui.button("Fit to window").clicked() {
            self.zoom = 1.0;
            self.pan = Vec2::ZERO;
        }
    }

    /// Draws the frame with overlays; returns a sampling gesture if the user made one.
    /// `robot_mask_px` is the robot mask radius in crop pixels, from the config.
    pub fn ui(&mut self, ui: &mut egui::Ui, classes: &[pb::ClassInfo], robot_mask_px: Option<f32>) -> Option<Sample> {
        let Some(tex_id) = self.frame_texture.as_ref().map(|t| t.id()) else {
            ui.centered_and_justified(|ui| {
                ui.spinner();
            });
            return None;
        };
        let [w, h] = self.shown.size;
        let (area, resp) = ui.allocate_exact_size(ui.available_size(), egui::Sense::click_and_drag());
        let fit = (area.width() / w as f32).min(area.height() / h as f32).max(0.01);
        self.zoom_and_pan(ui, &resp, area);
        let k = fit * self.zoom;
        let size = vec2(w as f32 * k, h as f32 * k);
        let rect = Rect::from_center_size(area.center() + self.pan, size);
        self.placed = Some((rect, k));
        let painter = ui.painter_at(area);
        painter.rect_filled(area, 0.0, Color32::from_gray(16));
        let uv = Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0));
        if self.show_frame {
            painter.image(tex_id, rect, uv, Color32::WHITE);
        } else {
            painter.rect_filled(rect, 0.0, Color32::BLACK);
        }
        if self.show_masks {
            for (id, t) in &self.mask_textures {
                let style = self.mask_styles.get(id).copied().unwrap_or_default();
                if style.visible {
                    painter.image(t.id(), rect, uv, Color32::from_white_alpha((style.opacity * 255.0) as u8));
                }
            }
        }
        // Crop pixels -> screen: the image may be scaled relative to the crop.
        let s = self.shown.scale.max(1e-3) * k;
        let to_screen = |x: f32, y: f32| -> Pos2 { rect.min + vec2(x * s, y * s) };
        let [cx, cy, r] = self.shown.mirror;
        if self.show_mirror {
            let c = to_screen(cx, cy);
            let stroke = Stroke::new(1.0, Color32::from_rgb(0, 220, 255));
            painter.circle_stroke(c, r * s, stroke);
            painter.line_segment([c - vec2(6.0, 0.0), c + vec2(6.0, 0.0)], stroke);
            painter.line_segment([c - vec2(0.0, 6.0), c + vec2(0.0, 6.0)], stroke);
        }
        if self.show_robot_mask
            && let Some(rm) = robot_mask_px
        {
            let c = to_screen(cx, cy);
            painter.circle(c, rm * s, Color32::from_black_alpha(90), Stroke::new(1.0, Color32::from_rgb(255, 80, 200)));
        }
        if self.show_crop {
            let (crop, [sw, sh]) = &self.shown.crop;
            painter.rect_stroke(rect, 0.0, Stroke::new(2.0, Color32::YELLOW), StrokeKind::Inside);
            painter.text(
                rect.left_top() + vec2(6.0, 4.0),
                egui::Align2::LEFT_TOP,
                format!("crop x {} y {}  {}x{} of {sw}x{sh}", crop.x, crop.y, crop.width, crop.height),
                egui::FontId::monospace(12.0),
                Color32::YELLOW,
            );
        }
        if self.show_detections {
            self.draw_detections(&painter, classes, &to_screen);
        }
        self.sample(ui, &resp, rect, k, &painter)
    }

    fn draw_detections(
        &self,
        painter: &egui::Painter,
        classes: &[pb::ClassInfo],
        to_screen: &dyn Fn(f32, f32) -> Pos2,
    ) {
        let dashed = Stroke::new(1.5, Color32::from_white_alpha(220));
        for d in self.reference.iter().filter(|d| d.rank == 0) {
            let Some(b) = &d.bbox else { continue };
            let (a, c) =
                (to_screen(b.x as f32, b.y as f32), to_screen((b.x + b.width) as f32, (b.y + b.height) as f32));
            let corners = vec![a, pos2(c.x, a.y), c, pos2(a.x, c.y), a];
            painter.extend(egui::Shape::dashed_line(&corners, dashed, 5.0, 4.0));
            painter.text(
                c + vec2(2.0, 2.0),
                egui::Align2::LEFT_TOP,
                "A",
                egui::FontId::proportional(12.0),
                dashed.color,
            );
        }
        self.draw_refused(painter, classes, to_screen);
        for d in self.shown.detections.iter().filter(|d| d.rank == 0 && d.visible) {
            let class = classes.iter().find(|c| c.id == d.class_id);
            let colour = class
                .map_or(Color32::WHITE, |c| Color32::from_rgb((c.rgb >> 16) as u8, (c.rgb >> 8) as u8, c.rgb as u8));
            if let Some(b) = &d.bbox {
                let r = Rect::from_min_max(
                    to_screen(b.x as f32, b.y as f32),
                    to_screen((b.x + b.width) as f32, (b.y + b.height) as f32),
                );
                painter.rect_stroke(r, 2.0, Stroke::new(2.0, colour), StrokeKind::Outside);
                let name = class.map_or("?", |c| c.name.as_str());
                let label = format!("{name} {:.0} cm {:.0}°", d.distance_cm, d.bearing_deg);
                painter.text(
                    r.left_top() - vec2(0.0, 2.0),
                    egui::Align2::LEFT_BOTTOM,
                    label,
                    egui::FontId::proportional(13.0),
                    colour,
                );
            }
            painter.circle_filled(to_screen(d.centroid_x_px, d.centroid_y_px), 3.0, colour);
        }
    }

    /// Candidates the robot's checks refused: a thin grey box with the class and the reason,
    /// so a user sees why the cable is not the ball.
    fn draw_refused(&self, painter: &egui::Painter, classes: &[pb::ClassInfo], to_screen: &dyn Fn(f32, f32) -> Pos2) {
        let grey = Color32::from_gray(170);
        for d in self.shown.detections.iter().filter(|d| !d.visible) {
            let Some(b) = &d.bbox else { continue };
            let r = Rect::from_min_max(
                to_screen(b.x as f32, b.y as f32),
                to_screen((b.x + b.width) as f32, (b.y + b.height) as f32),
            );
            painter.rect_stroke(r, 0.0, Stroke::new(1.0, grey), StrokeKind::Outside);
            let name = classes.iter().find(|c| c.id == d.class_id).map_or("?", |c| c.name.as_str());
            let label = format!("not {name}: {}", refusal_text(d.rejection()));
            painter.text(
                r.left_bottom() + vec2(0.0, 2.0),
                egui::Align2::LEFT_TOP,
                label,
                egui::FontId::proportional(11.0),
                grey,
            );
        }
    }

    fn zoom_and_pan(&mut self, ui: &egui::Ui, resp: &egui::Response, area: Rect) {
        // In calibration a double-click would be two marks, not "fit to window".
        if resp.double_clicked() && !self.calibrating {
            self.zoom = 1.0;
            self.pan = Vec2::ZERO;
        }
        if resp.dragged_by(egui::PointerButton::Secondary) || resp.dragged_by(egui::PointerButton::Middle) {
            self.pan += resp.drag_delta();
        }
        if let Some(p) = resp.hover_pos() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                let old = self.zoom;
                self.zoom = (self.zoom * (scroll / 200.0).exp()).clamp(1.0, 24.0);
                // Keep the image point under the pointer where it is.
                let c = area.center() + self.pan;
                self.pan += (p - c) * (1.0 - self.zoom / old);
            }
        }
        if self.zoom <= 1.0 {
            self.pan = Vec2::ZERO;
        }
    }

    fn sample(
        &mut self,
        ui: &egui::Ui,
        resp: &egui::Response,
        rect: Rect,
        k: f32,
        painter: &egui::Painter,
    ) -> Option<Sample> {
        let [w, h] = self.shown.size;
        let to_px = |p: Pos2| -> Pos2 { ((p - rect.min) / k).to_pos2() };
        let inside = |p: Pos2| p.x >= 0.0 && p.y >= 0.0 && (p.x as usize) < w && (p.y as usize) < h;
        self.hovered = resp.hover_pos().map(to_px).filter(|p| inside(*p)).and_then(|p| {
            let (x, y) = (p.x as u32, p.y as u32);
            (x < self.pixels.width && y < self.pixels.height).then(|| ([x, y], self.pixels.pixel(x, y)))
        });
        let mods = ui.input(|i| i.modifiers);
        if self.calibrating {
            return self.calibration_gesture(resp, rect, k);
        }
        let mut out = None;
        if resp.clicked()
            && let Some((px, _)) = self.hovered
        {
            if mods.shift {
                out = Some(Sample::Add(px));
            } else if mods.alt {
                out = Some(Sample::Remove(px));
            }
        }
        if resp.drag_started_by(egui::PointerButton::Primary) {
            // Where the button went down, not where the drag was recognised.
            self.dragging = ui.input(|i| i.pointer.press_origin()).or(resp.interact_pointer_pos()).map(to_px);
        }
        let clamp = |p: Pos2| pos2(p.x.clamp(0.0, w as f32), p.y.clamp(0.0, h as f32));
        if let (Some(a), Some(b)) = (self.dragging, resp.interact_pointer_pos().map(to_px)) {
            let (a, b) = (clamp(a), clamp(b));
            let px = [a.x.min(b.x) as u32, a.y.min(b.y) as u32, a.x.max(b.x).ceil() as u32, a.y.max(b.y).ceil() as u32];
            if resp.drag_stopped() {
                self.dragging = None;
                if px[2] > px[0] && px[3] > px[1] {
                    self.region = Some(px);
                    out = Some(Sample::Region(px));
                }
            } else {
                self.draw_region(painter, rect, k, px, Color32::WHITE);
            }
        } else if resp.drag_stopped() {
            self.dragging = None;
        }
        if self.dragging.is_none()
            && let Some(px) = self.region
        {
            self.draw_region(painter, rect, k, px, Color32::from_rgb(255, 255, 120));
        }
        out
    }

    fn calibration_gesture(&mut self, resp: &egui::Response, rect: Rect, k: f32) -> Option<Sample> {
        // Sub-pixel image coordinates with pixel centres at whole numbers, as the config's are.
        let to_px = |p: Pos2| -> [f64; 2] {
            let q = (p - rect.min) / k;
            [f64::from(q.x) - 0.5, f64::from(q.y) - 0.5]
        };
        let s = self.shown.scale.max(1e-3);
        let centre = rect.min + vec2((self.shown.mirror[0] * s + 0.5) * k, (self.shown.mirror[1] * s + 0.5) * k);
        if resp.drag_started_by(egui::PointerButton::Primary) {
            let origin = resp.ctx.input(|i| i.pointer.press_origin());
            self.dragging_centre = origin.is_some_and(|o| o.distance(centre) < 16.0);
        }
        if self.dragging_centre
            && let Some(p) = resp.interact_pointer_pos()
        {
            let done = resp.drag_stopped();
            if done {
                self.dragging_centre = false;
            }
            return Some(Sample::MoveCentre(to_px(p), done));
        }
        if resp.drag_stopped() {
            self.dragging_centre = false;
        }
        // The second click of a double-click is not another mark.
        if resp.clicked() && !resp.double_clicked() {
            return resp.interact_pointer_pos().map(|p| Sample::Click(to_px(p)));
        }
        None
    }

    fn draw_region(&self, painter: &egui::Painter, rect: Rect, k: f32, px: [u32; 4], colour: Color32) {
        let r = Rect::from_min_max(
            rect.min + vec2(px[0] as f32, px[1] as f32) * k,
            rect.min + vec2(px[2] as f32, px[3] as f32) * k,
        );
        painter.rect_stroke(r, 0.0, Stroke::new(1.5, colour), StrokeKind::Outside);
    }
}

/// What a refusal means, for the overlay.
pub fn refusal_text(r: pb::Rejection) -> &'static str {
    match r {
        pb::Rejection::None => "refused",
        pb::Rejection::TooSmall => "too small for its distance",
        pb::Rejection::TooLarge => "too large for its distance",
        pb::Rejection::Elongated => "long and thin",
        pb::Rejection::NotSolid => "not solid",
        pb::Rejection::OffFloor => "not on the floor",
        pb::Rejection::FloorBeyond => "floor behind it",
        pb::Rejection::SecondGoal => "a larger one is the goal",
        pb::Rejection::OnRobot => "on the robot itself",
    }
}
