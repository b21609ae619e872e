//! Drawing what the robot saw and believed in Rerun, through Rerun's Rust SDK (the `rerun`
//! feature): live from the frame loop's published frames (`omicam serve --rerun-connect` /
//! `--rerun-save`) or from a recording afterwards (`omicam recording export-rrd` with this
//! feature), with one set of entities and a blueprint laid out for review.
//!
//! Entities: `camera/image` (the picture), `camera/masks/<class>` (segmentation images coloured
//! by the classes' annotation context), `camera/detections` (labelled boxes), `field/lines`
//! (static), `field/robot` (pose, heading arrow and 1-sigma ellipse), `field/ball`,
//! `field/line_points` (coloured by distance to the nearest line), `field/rays`,
//! `field/obstacles`, and `stats/*` scalars; timelines `frame` and `capture_time`.

use std::path::Path;

use omicam_protocol::pb;

use crate::config::{Config, parse_hex_colour};
use crate::frame::{EncodedImage, Mask};

/// Where the logger writes.
pub enum RerunTarget<'a> {
    /// A viewer listening for gRPC (`rerun+http://HOST:PORT/proxy`; `None`: the default,
    /// a viewer on this machine).
    Connect(Option<&'a str>),
    /// An `.rrd` file.
    Save(&'a Path),
}

/// One Rerun recording stream, fed frame by frame.
pub struct RerunLog {
    rec: rerun::RecordingStream,
    /// Class id to name, for entity paths and labels.
    classes: Vec<String>,
    field: Option<crate::field::FieldModel>,
}

fn err(e: impl std::fmt::Display) -> String {
    format!("Rerun: {e}")
}

impl RerunLog {
    /// Opens a stream named after `robot` to `target` and sends the review layout.
    pub fn open(robot: &str, target: RerunTarget<'_>) -> Result<Self, String> {
        let app = rerun::ApplicationId::new_or_unknown(format!("omicam-{robot}"));
        let builder = rerun::RecordingStreamBuilder::new(app);
        let rec = match target {
            RerunTarget::Connect(None) => builder.connect_grpc().map_err(err)?,
            RerunTarget::Connect(Some(url)) => builder.connect_grpc_opts(url.to_string()).map_err(err)?,
            RerunTarget::Save(path) => builder.save(path).map_err(err)?,
        };
        blueprint().send(&rec, rerun::blueprint::BlueprintActivation::default()).map_err(err)?;
        Ok(Self { rec, classes: Vec::new(), field: None })
    }

    /// Puts a config in force: the classes' names and colours (for masks and boxes) and the
    /// field, drawn once.
    pub fn config(&mut self, config: &Config) -> Result<(), String> {
        self.classes = config.vision.classes.iter().map(|c| c.name.clone()).collect();
        let context: Vec<(u16, &str, rerun::Rgba32)> = config
            .vision
            .classes
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let rgb = parse_hex_colour(&c.colour).unwrap_or(0xFF_FF_FF);
                let colour = rerun::Rgba32::from_rgb((rgb >> 16) as u8, (rgb >> 8) as u8, rgb as u8);
                ((i + 1) as u16, c.name.as_str(), colour)
            })
            .collect();
        self.rec.log_static("camera", &rerun::AnnotationContext::new(context)).map_err(err)?;
        let field = config.load_field().map_err(err)?;
        if self.field.as_ref() != Some(&field) {
            let strips: Vec<Vec<[f32; 2]>> = field.primitives().iter().map(polyline).collect();
            let lines = rerun::LineStrips2D::new(strips).with_colors([rerun::Rgba32::from_rgb(230, 230, 230)]);
            self.rec.log_static("field/lines", &lines).map_err(err)?;
            self.field = Some(field);
        }
        Ok(())
    }

    /// Logs a processed frame: its message, and (when `picture` says so) the cropped view as a
    /// JPEG with every class's mask at the view's size, so boxes, masks and picture line up.
    pub fn processed(&mut self, frame: &crate::core::PublishedFrame, picture: bool) -> Result<(), String> {
        let msg = crate::frame_message::frame_message(frame);
        if !picture {
            return self.frame(&msg, None, &[]);
        }
        let (image, masks) = view_layers(&frame.vision, 80)?;
        self.frame(&msg, Some(&image), &masks.iter().map(|(i, m)| (*i, m)).collect::<Vec<_>>())
    }

    /// Logs one frame: its result, its picture when given, and the masks given (class id, mask).
    pub fn frame(
        &mut self,
        msg: &pb::Frame,
        picture: Option<&EncodedImage>,
        masks: &[(u32, &Mask)],
    ) -> Result<(), String> {
        let rec = &self.rec;
        rec.set_time_sequence("frame", msg.frame_number as i64);
        rec.set_timestamp_secs_since_epoch("capture_time", msg.capture_timestamp_us as f64 / 1e6);
        if let Some(p) = picture {
            let media = match p.format {
                crate::frame::ImageFormat::Jpeg => rerun::MediaType::jpeg(),
                crate::frame::ImageFormat::Png => rerun::MediaType::png(),
            };
            rec.log("camera/image", &rerun::EncodedImage::new(p.bytes.to_vec()).with_media_type(media)).map_err(err)?;
        }
        for (id, m) in masks {
            // Pixel value = class id + 1, the annotation context's key for the class.
            let value = (*id + 1).min(255) as u8;
            let data: Vec<u8> = m.data.iter().map(|&v| if v != 0 { value } else { 0 }).collect();
            let format = rerun::components::ImageFormat::segmentation([m.width, m.height], rerun::ChannelDatatype::U8);
            let name = self.classes.get(*id as usize).map_or_else(|| id.to_string(), Clone::clone);
            rec.log(format!("camera/masks/{name}"), &rerun::SegmentationImage::new(data, format)).map_err(err)?;
        }
        let best: Vec<&pb::Detection> = msg.detections.iter().filter(|d| d.visible).collect();
        let boxes = rerun::Boxes2D::from_mins_and_sizes(
            best.iter().map(|d| {
                let b = d.bbox.unwrap_or_default();
                [b.x as f32, b.y as f32]
            }),
            best.iter().map(|d| {
                let b = d.bbox.unwrap_or_default();
                [b.width as f32, b.height as f32]
            }),
        )
        .with_class_ids(best.iter().map(|d| (d.class_id + 1) as u16))
        .with_labels(best.iter().map(|d| {
            let name = self.classes.get(d.class_id as usize).map_or("?", String::as_str);
            format!("{name} #{} {:.0} cm {:.0}°", d.rank, d.distance_cm, d.bearing_deg)
        }));
        rec.log("camera/detections", &boxes).map_err(err)?;
        self.field_entities(msg)?;
        self.stats(msg)
    }

    fn field_entities(&self, msg: &pb::Frame) -> Result<(), String> {
        let rec = &self.rec;
        let Some((l, p)) = msg.localisation.as_ref().and_then(|l| l.pose.map(|p| (l, p))) else {
            rec.log("field/robot", &rerun::Clear::flat()).map_err(err)?;
            return Ok(());
        };
        let (s, c) = f64::from(p.heading_deg).to_radians().sin_cos();
        let at = [p.x_cm, p.y_cm];
        rec.log(
            "field/robot",
            &rerun::Points2D::new([at]).with_radii([9.0]).with_labels([format!("{:?}", l.status())]),
        )
        .map_err(err)?;
        rec.log(
            "field/robot/heading",
            &rerun::Arrows2D::from_vectors([[(c * 25.0) as f32, (s * 25.0) as f32]]).with_origins([at]),
        )
        .map_err(err)?;
        let ellipse = sigma_ellipse(at, l.sigma_x_cm, l.sigma_y_cm, l.cov_xy_cm2);
        rec.log("field/robot/uncertainty", &rerun::LineStrips2D::new([ellipse])).map_err(err)?;
        let pose = crate::coords::Pose { x_cm: p.x_cm.into(), y_cm: p.y_cm.into(), heading_deg: p.heading_deg.into() };
        let on_field = |x: f32, y: f32| {
            let f = pose.field_from_robot([f64::from(x), f64::from(y)]);
            [f[0] as f32, f[1] as f32]
        };
        if !l.line_points_cm.is_empty() {
            let points: Vec<[f32; 2]> = l.line_points_cm.chunks_exact(2).map(|q| on_field(q[0], q[1])).collect();
            // Coloured by how far each point lies from the nearest painted line: green on it, red 10 cm off.
            let colours: Vec<rerun::Rgba32> = points
                .iter()
                .map(|q| {
                    let d = self.field.as_ref().map_or(0.0, |f| f.nearest_line([q[0].into(), q[1].into()]).0);
                    let t = (d / 10.0).clamp(0.0, 1.0);
                    rerun::Rgba32::from_rgb((255.0 * t) as u8, (255.0 * (1.0 - t)) as u8, 60)
                })
                .collect();
            rec.log("field/line_points", &rerun::Points2D::new(points).with_colors(colours).with_radii([1.5]))
                .map_err(err)?;
        }
        if !l.rays.is_empty() {
            let strips: Vec<[[f32; 2]; 2]> = l
                .rays
                .iter()
                .map(|r| {
                    let (s, c) = f64::from(r.bearing_deg).to_radians().sin_cos();
                    let d = f64::from(r.observed_cm);
                    [at, on_field((c * d) as f32, (s * d) as f32)]
                })
                .collect();
            let colours: Vec<rerun::Rgba32> = l
                .rays
                .iter()
                .map(|r| {
                    if r.suspicious {
                        rerun::Rgba32::from_rgb(255, 80, 70)
                    } else {
                        rerun::Rgba32::from_rgb(120, 160, 255)
                    }
                })
                .collect();
            rec.log("field/rays", &rerun::LineStrips2D::new(strips).with_colors(colours)).map_err(err)?;
        }
        let obstacles: Vec<&pb::Obstacle> = l.obstacles.iter().collect();
        rec.log(
            "field/obstacles",
            &rerun::Points2D::new(obstacles.iter().map(|o| [o.field_x_cm, o.field_y_cm]))
                .with_radii(obstacles.iter().map(|o| o.width_cm / 2.0)),
        )
        .map_err(err)?;
        let ball_id = self.classes.iter().position(|c| c == "ball").map(|i| i as u32);
        let ball = msg.detections.iter().find(|d| Some(d.class_id) == ball_id && d.rank == 0 && d.has_field_position);
        match ball {
            Some(b) => rec
                .log(
                    "field/ball",
                    &rerun::Points2D::new([[b.field_x_cm, b.field_y_cm]])
                        .with_radii([4.3])
                        .with_colors([rerun::Rgba32::from_rgb(255, 150, 40)]),
                )
                .map_err(err)?,
            None => rec.log("field/ball", &rerun::Clear::flat()).map_err(err)?,
        }
        Ok(())
    }

    fn stats(&self, msg: &pb::Frame) -> Result<(), String> {
        let rec = &self.rec;
        if let Some(s) = &msg.stats {
            rec.log("stats/fps", &rerun::Scalars::new([f64::from(s.fps)])).map_err(err)?;
            for t in &s.stages {
                rec.log(
                    format!("stats/stage_ms/{}", t.stage),
                    &rerun::Scalars::new([f64::from(t.elapsed_us) / 1000.0]),
                )
                .map_err(err)?;
            }
        }
        if let Some(l) = &msg.localisation {
            rec.log("stats/cost", &rerun::Scalars::new([f64::from(l.cost)])).map_err(err)?;
            rec.log("stats/inliers", &rerun::Scalars::new([f64::from(l.inliers)])).map_err(err)?;
        }
        Ok(())
    }

    /// Waits until what was logged has been written or sent.
    pub fn flush(&self) -> Result<(), String> {
        self.rec.flush_blocking().map_err(err)
    }
}

/// A step's cropped view as a JPEG and every class's mask at the view's size (class id, mask).
fn view_layers(vision: &crate::vision::VisionOutput, quality: u8) -> Result<(EncodedImage, Vec<(u32, Mask)>), String> {
    let view = &vision.view;
    let jpeg = crate::jpeg::default_codec().encode(view, quality).map_err(err)?;
    let image = EncodedImage { format: crate::frame::ImageFormat::Jpeg, bytes: jpeg.into() };
    let masks =
        vision.masks.iter().enumerate().map(|(i, m)| (i as u32, m.resize_nearest(view.width, view.height))).collect();
    Ok((image, masks))
}

/// The review layout: the camera with its masks and boxes beside the field, the stats below.
fn blueprint() -> rerun::blueprint::Blueprint {
    use rerun::blueprint::{Blueprint, Horizontal, Spatial2DView, TimeSeriesView, Vertical};
    Blueprint::new(Vertical::new([
        Horizontal::new([
            Spatial2DView::new("Camera").with_origin("camera").into(),
            Spatial2DView::new("Field").with_origin("field").into(),
        ])
        .into(),
        TimeSeriesView::new("Stats").with_origin("stats").into(),
    ]))
}

/// A field primitive as a line strip.
fn polyline(p: &crate::field::Primitive) -> Vec<[f32; 2]> {
    use crate::field::Primitive;
    let arc = |c: [f64; 2], r: f64, start: f64, sweep: f64| -> Vec<[f32; 2]> {
        let n = ((sweep * r / 2.0).ceil() as usize).clamp(8, 256);
        (0..=n)
            .map(|i| {
                let a = start + sweep * i as f64 / n as f64;
                [(c[0] + r * a.cos()) as f32, (c[1] + r * a.sin()) as f32]
            })
            .collect()
    };
    match *p {
        Primitive::Segment { a, b } => vec![[a[0] as f32, a[1] as f32], [b[0] as f32, b[1] as f32]],
        Primitive::Arc { c, r, start, sweep } => arc(c, r, start, sweep),
        Primitive::Point { c, radius } => arc(c, radius.max(1.0), 0.0, std::f64::consts::TAU),
    }
}

/// The 1-sigma ellipse of a pose's x/y covariance, as a closed strip.
fn sigma_ellipse(at: [f32; 2], sx: f32, sy: f32, cov: f32) -> Vec<[f32; 2]> {
    let (a, b, c) = (f64::from(sx).powi(2), f64::from(cov), f64::from(sy).powi(2));
    let mean = (a + c) / 2.0;
    let spread = (((a - c) / 2.0).powi(2) + b * b).sqrt();
    let (l1, l2) = ((mean + spread).max(0.0).sqrt(), (mean - spread).max(0.0).sqrt());
    let angle = 0.5 * (2.0 * b).atan2(a - c);
    let (s, co) = angle.sin_cos();
    (0..=48)
        .map(|i| {
            let t = std::f64::consts::TAU * f64::from(i) / 48.0;
            let (u, v) = (l1 * t.cos(), l2 * t.sin());
            [at[0] + (u * co - v * s) as f32, at[1] + (u * s + v * co) as f32]
        })
        .collect()
}

/// Draws a recording in a Rerun file: every recorded frame's figures, and where its picture was
/// kept the cropped view with every class's mask, made again by the step with the config recorded
/// as in force (masks are not recorded; the step is a pure function of picture and config).
/// `progress(done, total)` is called as frames go; returns the frames drawn.
pub fn export_drawn(
    recording: &super::Recording,
    out: &Path,
    mut progress: impl FnMut(u64, u64),
) -> Result<u64, String> {
    if out.exists() {
        return Err(format!("{} exists: choose a new name (an export never overwrites)", out.display()));
    }
    let robot = recording.path().file_stem().map_or_else(|| "recording".into(), |s| s.to_string_lossy().to_string());
    let mut log = RerunLog::open(&robot, RerunTarget::Save(out))?;
    let mut restep = super::Restep::default();
    let total = recording.frames.len() as u64;
    for (done, rf) in recording.frames.iter().enumerate() {
        progress(done as u64, total);
        let Some(msg) = &rf.frame else { continue };
        if rf.image.is_none() {
            log.frame(msg, None, &[])?;
            continue;
        }
        let (frame, config) = restep.step(recording, rf)?;
        if let Some(c) = config {
            log.config(&c)?;
        }
        let (picture, masks) = view_layers(&frame.vision, 85)?;
        // The recorded figures (what the robot had), over the picture and masks made again.
        log.frame(msg, Some(&picture), &masks.iter().map(|(i, m)| (*i, m)).collect::<Vec<_>>())?;
    }
    progress(total, total);
    log.flush()?;
    Ok(total)
}
