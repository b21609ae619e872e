//! The threshold editor: one class's colour space, boxes and exclusion boxes as range sliders
//! with numeric fields, sampling from the image, and fitting a box to a dragged region.
//!
//! Every change is a [`Session::edit`] of the whole `boxes` or `exclude` list of the class, so
//! undo restores exact prior definitions and the robot validates the class as a whole.

use egui::{Color32, RichText};
use egui_plot::{Bar, BarChart, Plot, VLine};
use omicam::config::ClassConfig;
use omicam::frame::RgbImage;
use omicam::vision::{ColourBox, ColourSpace};

use super::camera::Sample;
use crate::tuning::sampling::{self, box_around, default_margin, extend_box, fit_box};
use crate::tuning::{Session, problems_text};

/// Which list of a class a box is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoxList {
    /// `boxes`: colours in the class.
    Include,
    /// `exclude`: colours removed from it.
    Exclude,
}

impl BoxList {
    fn key(self) -> &'static str {
        match self {
            BoxList::Include => "boxes",
            BoxList::Exclude => "exclude",
        }
    }
}

/// Colours of a dragged region, kept to fit a box to.
#[derive(Debug, Clone, PartialEq)]
pub struct RegionFit {
    /// The region in image pixels, `[x0, y0, x1, y1]`.
    pub rect: [u32; 4],
    /// Its colours (subsampled to at most [`MAX_REGION_COLOURS`]).
    pub colours: Vec<[u8; 3]>,
    /// Whether they are the robot's raw pixels (else the JPEG's).
    pub raw: bool,
    /// The frame they were read from.
    pub frame_number: u64,
}

/// Where sampled colours came from: which frame, and whether they are the robot's raw pixels
/// (else the JPEG's on screen).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelSource {
    /// The frame the colours were read from (the one on screen when the user clicked).
    pub frame_number: u64,
    /// The robot's raw pixels, not the JPEG's.
    pub raw: bool,
}

/// A colour added or removed by a click, and where it came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SampledColour {
    /// The colour, RGB.
    pub rgb: [u8; 3],
    /// Where it was read.
    pub source: PixelSource,
}

/// Most colours kept from a region; a regular subsample beyond that keeps fitting instant.
pub const MAX_REGION_COLOURS: usize = 40_000;

/// UI state of the threshold editor.
pub struct ThresholdEditor {
    /// Name of the selected class.
    pub class: String,
    /// Box that Shift-click grows (index into the class's boxes).
    pub target_box: usize,
    /// Central share of a region's colours a fitted box holds, per cent.
    pub percentile: f64,
    /// The last dragged region.
    pub region: Option<RegionFit>,
    /// Why the last edit was refused, if it was.
    pub problem: Option<String>,
    /// What the last colour-space change did to the class.
    pub space_note: Option<String>,
    /// The last colour added or removed by a click.
    pub last_colour: Option<SampledColour>,
    /// Sampling gestures waiting for the robot's raw pixels, in order: `(tag, gesture)`.
    pub waiting: Vec<(u64, Sample)>,
    next_gesture: u64,
    drag_gesture: Option<u64>,
}

impl Default for ThresholdEditor {
    fn default() -> Self {
        Self {
            class: String::new(),
            target_box: 0,
            percentile: 95.0,
            region: None,
            problem: None,
            space_note: None,
            last_colour: None,
            waiting: Vec::new(),
            next_gesture: 1,
            drag_gesture: None,
        }
    }
}

/// A list of boxes as a TOML inline array, the value of a `boxes` or `exclude` key.
pub fn boxes_toml(boxes: &[ColourBox]) -> String {
    let v = |a: [f64; 3]| format!("[{}, {}, {}]", a[0], a[1], a[2]);
    let items: Vec<String> = boxes.iter().map(|b| format!("{{ min = {}, max = {} }}", v(b.min), v(b.max))).collect();
    format!("[{}]", items.join(", "))
}

fn class_key(name: &str, leaf: &str) -> String {
    format!("vision.classes[{name}].{leaf}")
}

/// Every fourth level per channel plus 255 (65³ = 274,625 colours): enough to measure a class
/// or bound a box, in tens of milliseconds.
pub const CUBE_SAMPLE: usize = 65 * 65 * 65;

fn cube_sample() -> impl Iterator<Item = [u8; 3]> {
    let levels = || (0..=255u8).step_by(4).chain(std::iter::once(255));
    levels().flat_map(move |r| levels().flat_map(move |g| levels().map(move |b| [r, g, b])))
}

/// How many colours of the cube sample a class takes in.
pub fn colour_count(def: &omicam::vision::ClassDef) -> usize {
    cube_sample().filter(|&c| def.contains(c)).count()
}

/// The box in `to` that covers the colours `b` holds in `from` (their bounding box; hue as the
/// shortest arc). `None` if the box holds no 8-bit colour.
pub fn convert_box(b: &ColourBox, from: ColourSpace, to: ColourSpace) -> Option<ColourBox> {
    if from == to {
        return Some(*b);
    }
    let inside: Vec<[u8; 3]> = cube_sample().filter(|&c| b.contains(from, from.from_rgb(c))).collect();
    fit_box(&inside, to, 100.0)
}

impl ThresholdEditor {
    fn selected<'a>(&mut self, session: &'a Session) -> Option<&'a ClassConfig> {
        let classes = &session.config().vision.classes;
        if !classes.iter().any(|c| c.name == self.class) {
            self.class = classes.first()?.name.clone();
        }
        classes.iter().find(|c| c.name == self.class)
    }

    fn gesture(&mut self) -> u64 {
        self.next_gesture += 1;
        self.next_gesture
    }

    fn set_list(
        &mut self,
        session: &mut Session,
        label: &str,
        list: BoxList,
        boxes: &[ColourBox],
        gesture: Option<u64>,
    ) {
        let edit = vec![(class_key(&self.class, list.key()), boxes_toml(boxes))];
        self.problem =
            session.edit(&format!("{}: {label}", self.class), edit, gesture).err().map(|p| problems_text(&p, "\n"));
    }

    /// The crop rectangle a gesture needs the colours of (`scale`: image pixels per crop pixel).
    pub fn rect_of(sample: &Sample, scale: f64) -> Option<omicam_protocol::pb::Rect> {
        let c = |v: u32| (f64::from(v) / scale).floor() as u32;
        let e = |v: u32| (f64::from(v) / scale).ceil() as u32;
        // A clicked pixel is the crop pixel under its centre.
        let centre = |v: u32| ((f64::from(v) + 0.5) / scale).floor() as u32;
        match *sample {
            Sample::Add([x, y]) | Sample::Remove([x, y]) => {
                Some(omicam_protocol::pb::Rect { x: centre(x), y: centre(y), width: 1, height: 1 })
            }
            Sample::Region([x0, y0, x1, y1]) => Some(omicam_protocol::pb::Rect {
                x: c(x0),
                y: c(y0),
                width: (e(x1) - c(x0)).max(1),
                height: (e(y1) - c(y0)).max(1),
            }),
            _ => None,
        }
    }

    /// Acts on a sampling gesture with colours read from the JPEG `pixels` of frame
    /// `frame_number` on screen (when the robot cannot send raw ones).
    pub fn apply_sample(&mut self, session: &mut Session, sample: &Sample, pixels: &RgbImage, frame_number: u64) {
        let colours = match *sample {
            Sample::Add([x, y]) | Sample::Remove([x, y]) if x < pixels.width && y < pixels.height => {
                vec![pixels.pixel(x, y)]
            }
            Sample::Region(rect) => region_colours(pixels, rect).colours,
            _ => return,
        };
        self.apply_colours(session, sample, &colours, PixelSource { frame_number, raw: false });
    }

    /// Acts on a sampling gesture with its colours, read from `source`.
    pub fn apply_colours(&mut self, session: &mut Session, sample: &Sample, colours: &[[u8; 3]], source: PixelSource) {
        let Some(class) = self.selected(session).cloned() else { return };
        let Some(&first) = colours.first() else { return };
        let space = class.space;
        match *sample {
            Sample::Add([x, y]) => {
                let v = space.from_rgb(first);
                let mut boxes = class.boxes.clone();
                match boxes.get_mut(self.target_box) {
                    Some(b) => *b = extend_box(b, space, v),
                    None => {
                        boxes.push(box_around(space, v, default_margin(space)));
                        self.target_box = boxes.len() - 1;
                    }
                }
                self.last_colour = Some(SampledColour { rgb: first, source });
                // Exclusions win over boxes: one that holds the colour would hide the addition.
                let exclude: Vec<ColourBox> = class.exclude.iter().filter(|b| !b.contains(space, v)).copied().collect();
                let mut edits = vec![(class_key(&self.class, "boxes"), boxes_toml(&boxes))];
                if exclude.len() != class.exclude.len() {
                    edits.push((class_key(&self.class, "exclude"), boxes_toml(&exclude)));
                }
                let label = format!("{}: add colour at ({x}, {y})", self.class);
                self.problem = session.edit(&label, edits, None).err().map(|p| problems_text(&p, "\n"));
            }
            Sample::Remove([x, y]) => {
                let v = space.from_rgb(first);
                let mut exclude = class.exclude.clone();
                exclude.push(box_around(space, v, default_margin(space)));
                self.last_colour = Some(SampledColour { rgb: first, source });
                self.set_list(session, &format!("remove colour at ({x}, {y})"), BoxList::Exclude, &exclude, None);
            }
            Sample::Region(rect) => {
                self.region = Some(RegionFit {
                    rect,
                    colours: colours.to_vec(),
                    raw: source.raw,
                    frame_number: source.frame_number,
                })
            }
            _ => {}
        }
    }

    /// Draws the editor for the selected class.
    pub fn ui(&mut self, ui: &mut egui::Ui, session: &mut Session) {
        let Some(class) = self.selected(session).cloned() else {
            ui.label("The robot's config has no classes.");
            return;
        };
        ui.horizontal(|ui| {
            let l = ui.label("Class");
            egui::ComboBox::from_id_salt("class")
                .selected_text(&self.class)
                .show_ui(ui, |ui| {
                    for c in &session.config().vision.classes {
                        let swatch = omicam::config::parse_hex_colour(&c.colour).map_or(Color32::GRAY, |rgb| {
                            Color32::from_rgb((rgb >> 16) as u8, (rgb >> 8) as u8, rgb as u8)
                        });
                        let text = RichText::new(&c.name).color(swatch);
                        if ui.selectable_label(self.class == c.name, text).clicked() {
                            self.class = c.name.clone();
                            self.target_box = 0;
                        }
                    }
                })
                .response
                .labelled_by(l.id);
        });
        ui.horizontal(|ui| {
            ui.label("Colour space");
            for s in ColourSpace::ALL {
                if ui.selectable_label(class.space == s, sampling::name(s)).clicked() && class.space != s {
                    self.change_space(session, &class, s);
                }
            }
        });
        if let Some(p) = &self.problem {
            ui.label(RichText::new(p).color(Color32::from_rgb(255, 110, 90)));
        }
        if let Some(n) = &self.space_note {
            ui.label(RichText::new(n).small());
        }
        ui.separator();
        let space = class.space;
        self.list_ui(ui, session, &class.boxes, space, BoxList::Include);
        ui.separator();
        self.list_ui(ui, session, &class.exclude, space, BoxList::Exclude);
        ui.separator();
        self.region_ui(ui, session, &class);
    }

    fn change_space(&mut self, session: &mut Session, class: &ClassConfig, to: ColourSpace) {
        let conv = |bs: &[ColourBox]| bs.iter().filter_map(|b| convert_box(b, class.space, to)).collect::<Vec<_>>();
        let name = match to {
            ColourSpace::Rgb => "rgb",
            ColourSpace::Hsv => "hsv",
            ColourSpace::Yuv => "yuv",
            ColourSpace::Lab => "lab",
        };
        let edits = vec![
            (class_key(&class.name, "space"), format!("\"{name}\"")),
            (class_key(&class.name, "boxes"), boxes_toml(&conv(&class.boxes))),
            (class_key(&class.name, "exclude"), boxes_toml(&conv(&class.exclude))),
        ];
        let before = colour_count(&class.def());
        self.problem = session
            .edit(&format!("{}: colour space {}", class.name, sampling::name(to)), edits, None)
            .err()
            .map(|p| problems_text(&p, "\n"));
        // A box in one space is not a box in another: say how much the class changed.
        if self.problem.is_none()
            && let Some(now) = session.config().vision.classes.iter().find(|c| c.name == class.name)
        {
            let after = colour_count(&now.def());
            self.space_note = Some(format!(
                "{} held {before} of {CUBE_SAMPLE} sampled colours in {}, {after} in {}",
                class.name,
                sampling::name(class.space),
                sampling::name(to)
            ));
        }
    }

    fn list_ui(
        &mut self,
        ui: &mut egui::Ui,
        session: &mut Session,
        boxes: &[ColourBox],
        space: ColourSpace,
        list: BoxList,
    ) {
        let title = match list {
            BoxList::Include => "Boxes",
            BoxList::Exclude => "Exclusion boxes",
        };
        let mut edited: Option<(Vec<ColourBox>, String, Option<u64>)> = None;
        ui.horizontal(|ui| {
            ui.label(RichText::new(title).strong());
            let add = if list == BoxList::Include { "Add box" } else { "Add exclusion box" };
            if ui.button(add).clicked() {
                let mut b = boxes.to_vec();
                let ranges = space.ranges();
                // A new box starts as the middle third of each channel: visible, easy to grow.
                let third = |c: usize| {
                    let (lo, hi) = ranges[c];
                    (lo + (hi - lo) / 3.0, lo + 2.0 * (hi - lo) / 3.0)
                };
                let t = [third(0), third(1), third(2)];
                b.push(ColourBox { min: t.map(|r| r.0.round()), max: t.map(|r| r.1.round()) });
                edited = Some((b, format!("add {}", add.to_lowercase().trim_start_matches("add ")), None));
            }
        });
        let channels = space.channels();
        let ranges = space.ranges();
        let slider_width = 80.0;
        for (i, b) in boxes.iter().enumerate() {
            ui.horizontal(|ui| {
                if list == BoxList::Include {
                    ui.radio_value(&mut self.target_box, i, format!("Box {}", i + 1))
                        .on_hover_text("Shift-click on the image grows this box");
                } else {
                    ui.label(format!("Exclusion {}", i + 1));
                }
                ui.label(RichText::new(swatch_text(space, b)).monospace().weak());
                if ui.small_button("Remove").clicked() {
                    let mut v = boxes.to_vec();
                    v.remove(i);
                    edited = Some((v, format!("remove {} {}", list.key(), i + 1), None));
                }
            });
            ui.spacing_mut().slider_width = slider_width;
            for c in 0..3 {
                ui.horizontal(|ui| {
                    let (lo, hi) = ranges[c];
                    let mut min = b.min[c];
                    let mut max = b.max[c];
                    let step = if space == ColourSpace::Rgb || space == ColourSpace::Yuv { 1.0 } else { 0.5 };
                    // Typed values apply when the field is left, not per keystroke.
                    let rmin = ui.add(
                        egui::Slider::new(&mut min, lo..=hi)
                            .step_by(step)
                            .text(format!("{} min", channels[c]))
                            .update_while_editing(false),
                    );
                    let rmax = ui.add(
                        egui::Slider::new(&mut max, lo..=hi)
                            .step_by(step)
                            .text(format!("{} max", channels[c]))
                            .update_while_editing(false),
                    );
                    for (r, which) in [(&rmin, "min"), (&rmax, "max")] {
                        if r.drag_started() {
                            self.drag_gesture = Some(self.gesture());
                        }
                        if r.changed() {
                            let mut v = boxes.to_vec();
                            v[i].min[c] = min;
                            v[i].max[c] = max;
                            let gesture = if r.dragged() { self.drag_gesture } else { None };
                            let name = if list == BoxList::Include { "box" } else { "exclusion" };
                            edited = Some((v, format!("{name} {} {} {which}", i + 1, channels[c]), gesture));
                        }
                        if r.drag_stopped() {
                            self.drag_gesture = None;
                        }
                    }
                });
            }
        }
        if boxes.is_empty() {
            ui.label(RichText::new("none").weak());
        }
        if let Some((v, label, gesture)) = edited {
            self.set_list(session, &label, list, &v, gesture);
        }
    }

    fn region_ui(&mut self, ui: &mut egui::Ui, session: &mut Session, class: &ClassConfig) {
        ui.label(RichText::new("Fit to a region").strong());
        let Some(region) = self.region.clone() else {
            ui.label(RichText::new("Drag a rectangle on the image to fit a box to its colours.").weak());
            return;
        };
        let space = class.space;
        let [x0, y0, x1, y1] = region.rect;
        let from = if region.raw { "the robot's raw pixels" } else { "the JPEG (the robot sent no raw pixels)" };
        ui.label(format!("{}x{} px at ({x0}, {y0}), {} colours from {from}", x1 - x0, y1 - y0, region.colours.len()));
        ui.add(egui::Slider::new(&mut self.percentile, 50.0..=100.0).text("percentile %"));
        let Some(fitted) = fit_box(&region.colours, space, self.percentile) else { return };
        ui.label(RichText::new(format!("fitted: {}", swatch_text(space, &fitted))).monospace());
        let hist = sampling::histograms(&region.colours, space, 64);
        let ranges = space.ranges();
        for c in 0..3 {
            let (lo, hi) = ranges[c];
            let width = (hi - lo) / 64.0;
            let bars: Vec<Bar> = hist[c]
                .iter()
                .enumerate()
                .map(|(i, &n)| Bar::new(lo + (i as f64 + 0.5) * width, n as f64).width(width))
                .collect();
            let name = space.channels()[c];
            Plot::new(("region-hist", c))
                .height(56.0)
                .show_axes([true, false])
                .allow_drag(false)
                .allow_zoom(false)
                .allow_scroll(false)
                .include_x(lo)
                .include_x(hi)
                .show(ui, |p| {
                    p.bar_chart(BarChart::new(name, bars).color(Color32::from_rgb(120, 170, 255)));
                    p.vline(VLine::new(format!("{name} min"), fitted.min[c]).color(Color32::YELLOW));
                    p.vline(VLine::new(format!("{name} max"), fitted.max[c]).color(Color32::YELLOW));
                });
        }
        ui.horizontal(|ui| {
            if ui.button("Add as box").clicked() {
                let mut b = class.boxes.clone();
                b.push(fitted);
                self.target_box = b.len() - 1;
                self.set_list(session, "add fitted box", BoxList::Include, &b, None);
            }
            if !class.boxes.is_empty() && ui.button(format!("Replace box {}", self.target_box + 1)).clicked() {
                let mut b = class.boxes.clone();
                let i = self.target_box.min(b.len() - 1);
                b[i] = fitted;
                self.set_list(session, &format!("replace box {} by fit", i + 1), BoxList::Include, &b, None);
            }
            if ui.button("Exclude").clicked() {
                let mut b = class.exclude.clone();
                b.push(fitted);
                self.set_list(session, "exclude fitted box", BoxList::Exclude, &b, None);
            }
        });
    }
}

/// A box's ranges as `H 10-35 S 60-100 V 35-100`.
fn swatch_text(space: ColourSpace, b: &ColourBox) -> String {
    let ch = space.channels();
    (0..3).map(|c| format!("{} {}-{}", ch[c], b.min[c], b.max[c])).collect::<Vec<_>>().join(" ")
}

/// The colours of `rect` in `pixels`, subsampled regularly to at most [`MAX_REGION_COLOURS`].
pub fn region_colours(pixels: &RgbImage, rect: [u32; 4]) -> RegionFit {
    let [x0, y0, x1, y1] = [rect[0], rect[1], rect[2].min(pixels.width), rect[3].min(pixels.height)];
    let n = (x1.saturating_sub(x0) as usize) * (y1.saturating_sub(y0) as usize);
    let step = ((n as f64 / MAX_REGION_COLOURS as f64).sqrt().ceil() as u32).max(1);
    let mut colours = Vec::new();
    for y in (y0..y1).step_by(step as usize) {
        for x in (x0..x1).step_by(step as usize) {
            colours.push(pixels.pixel(x, y));
        }
    }
    RegionFit { rect, colours, raw: false, frame_number: 0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boxes_are_written_as_toml_the_config_reads_back() {
        let b = vec![ColourBox { min: [10.0, 60.5, 35.0], max: [35.0, 100.0, 100.0] }];
        let text = boxes_toml(&b);
        assert_eq!(text, "[{ min = [10, 60.5, 35], max = [35, 100, 100] }]");
        #[derive(serde::Deserialize)]
        struct W {
            boxes: Vec<ColourBox>,
        }
        let w: W = toml::from_str(&format!("boxes = {text}")).unwrap();
        assert_eq!(w.boxes, b);
        assert_eq!(boxes_toml(&[]), "[]");
    }

    #[test]
    fn converting_a_box_covers_the_same_colours() {
        let rgb = ColourBox::rgb([200, 100, 0], [255, 160, 40]);
        let hsv = convert_box(&rgb, ColourSpace::Rgb, ColourSpace::Hsv).unwrap();
        for c in [[200u8, 100, 0], [255, 160, 40], [230, 130, 20]] {
            assert!(hsv.contains(ColourSpace::Hsv, ColourSpace::Hsv.from_rgb(c)), "{c:?} in {hsv:?}");
        }
        assert!(!hsv.contains(ColourSpace::Hsv, ColourSpace::Hsv.from_rgb([0, 0, 255])));
        let empty = ColourBox { min: [300.0; 3], max: [300.0; 3] };
        assert_eq!(convert_box(&empty, ColourSpace::Rgb, ColourSpace::Lab), None);
    }

    #[test]
    fn a_region_is_subsampled_evenly_when_large() {
        let img = RgbImage::from_raw(400, 400, vec![7; 400 * 400 * 3]).unwrap();
        let r = region_colours(&img, [0, 0, 400, 400]);
        assert!(
            r.colours.len() <= MAX_REGION_COLOURS && r.colours.len() > MAX_REGION_COLOURS / 2,
            "{}",
            r.colours.len()
        );
        let small = region_colours(&img, [10, 10, 20, 15]);
        assert_eq!(small.colours.len(), 50);
        let clipped = region_colours(&img, [390, 390, 999, 999]);
        assert_eq!(clipped.colours.len(), 100);
    }
}
