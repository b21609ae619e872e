//! The camera view: the live frame with mask overlays, detections and the mirror circle.

use egui::{Color32, Pos2, Rect, Stroke, StrokeKind, TextureHandle, TextureOptions, pos2, vec2};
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
}

/// UI state of the camera view; owns the textures it updates in place.
#[derive(Default)]
pub struct CameraView {
    frame_texture: Option<TextureHandle>,
    mask_textures: Vec<(u32, TextureHandle)>,
    shown: Shown,
    /// Draw class masks over the frame.
    pub show_masks: bool,
    /// Mask opacity, 0-1.
    pub mask_opacity: f32,
    /// Draw detections.
    pub show_detections: bool,
    /// Draw the mirror circle and centre.
    pub show_mirror: bool,
    /// Frames shown since connecting.
    pub frames_shown: u64,
}

impl CameraView {
    /// A view with overlays on.
    pub fn new() -> Self {
        Self { show_masks: true, mask_opacity: 0.6, show_detections: true, show_mirror: true, ..Default::default() }
    }

    /// Newest frame number shown (0 before the first).
    pub fn frame_number(&self) -> u64 {
        self.shown.frame_number
    }

    /// Uploads a new frame into the view's textures (one texture per image, updated in place).
    pub fn set_frame(&mut self, ctx: &egui::Context, f: DecodedFrame) {
        let size = f.image.size;
        match &mut self.frame_texture {
            Some(t) => t.set(f.image, TextureOptions::LINEAR),
            None => self.frame_texture = Some(ctx.load_texture("camera-frame", f.image, TextureOptions::LINEAR)),
        }
        self.mask_textures.retain(|(id, _)| f.masks.iter().any(|(m, _)| m == id));
        for (id, img) in f.masks {
            match self.mask_textures.iter_mut().find(|(m, _)| *m == id) {
                Some((_, t)) => t.set(img, TextureOptions::NEAREST),
                None => {
                    self.mask_textures.push((id, ctx.load_texture(format!("mask-{id}"), img, TextureOptions::NEAREST)))
                }
            }
        }
        self.shown = Shown {
            frame_number: f.frame_number,
            size,
            detections: f.detections,
            stats: f.stats,
            mirror: f.mirror,
            latency_ms: f.latency_ms,
            scale: f.scale,
        };
        self.frames_shown += 1;
    }

    /// Latency of the frame on screen, ms.
    pub fn latency_ms(&self) -> f64 {
        self.shown.latency_ms
    }

    /// Server-side stats of the frame on screen.
    pub fn server_stats(&self) -> &pb::Stats {
        &self.shown.stats
    }

    /// Overlay toggles, for the toolbar.
    pub fn toolbar_ui(&mut self, ui: &mut egui::Ui) {
        ui.checkbox(&mut self.show_masks, "Masks");
        ui.add_enabled(self.show_masks, egui::Slider::new(&mut self.mask_opacity, 0.0..=1.0).text("Opacity"));
        ui.checkbox(&mut self.show_detections, "Detections");
        ui.checkbox(&mut self.show_mirror, "Mirror");
    }

    /// Draws the frame, fitted to the available space, with overlays.
    pub fn ui(&mut self, ui: &mut egui::Ui, classes: &[pb::ClassInfo]) {
        let Some(tex) = &self.frame_texture else {
            ui.centered_and_justified(|ui| {
                ui.spinner();
            });
            return;
        };
        let [w, h] = self.shown.size;
        let avail = ui.available_size();
        let k = (avail.x / w as f32).min(avail.y / h as f32).max(0.05);
        let (rect, _resp) = ui.allocate_exact_size(vec2(w as f32 * k, h as f32 * k), egui::Sense::hover());
        let painter = ui.painter_at(rect);
        let uv = Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0));
        painter.image(tex.id(), rect, uv, Color32::WHITE);
        if self.show_masks {
            let tint = Color32::from_white_alpha((self.mask_opacity * 255.0) as u8);
            for (_, t) in &self.mask_textures {
                painter.image(t.id(), rect, uv, tint);
            }
        }
        // Crop pixels -> screen: the image may be scaled relative to the crop.
        let s = self.shown.scale.max(1e-3) * k;
        let to_screen = |x: f32, y: f32| -> Pos2 { rect.min + vec2(x * s, y * s) };
        if self.show_mirror {
            let [cx, cy, r] = self.shown.mirror;
            let c = to_screen(cx, cy);
            let stroke = Stroke::new(1.0, Color32::from_rgb(0, 220, 255));
            painter.circle_stroke(c, r * s, stroke);
            painter.line_segment([c - vec2(6.0, 0.0), c + vec2(6.0, 0.0)], stroke);
            painter.line_segment([c - vec2(0.0, 6.0), c + vec2(0.0, 6.0)], stroke);
        }
        if self.show_detections {
            for d in self.shown.detections.iter().filter(|d| d.rank == 0) {
                let class = classes.iter().find(|c| c.id == d.class_id);
                let colour = class.map_or(Color32::WHITE, |c| {
                    Color32::from_rgb((c.rgb >> 16) as u8, (c.rgb >> 8) as u8, c.rgb as u8)
                });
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
    }
}
