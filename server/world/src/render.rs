//! The ray-casting renderer: every mirror pixel's ray is precomputed once; a frame rotates the
//! rays by the robot's heading, meets the floor texture, the board walls and the raised objects,
//! and records which object each pixel shows, so the image and its ground truth are one model.

use super::camera::MirrorCamera;
use super::objects::{self, Object, ObjectKind, Ray, Shape};
use super::scene::{Lighting, Noise, Scene, SceneSpec, SceneState};
use super::texture::FloorTexture;
use super::truth::{FrameTruth, ObjectTruth};
use omicam_core::coords;
use omicam_core::field::FieldModel;
use omicam_core::frame::RgbImage;
use omicam_core::jpeg::JpegCodec;

/// RoboCupJunior ball radius (a 74 mm ball).
pub const BALL_RADIUS_CM: f64 = 3.7;
const BALL_RGB: [f32; 3] = [255.0, 105.0, 20.0];
const BODY_RGB: [u8; 3] = [48, 48, 54];
const NO_RAY: u32 = u32::MAX;

#[derive(Clone, Copy)]
struct PixelRay {
    pixel: u32,
    forward: f32,
    left: f32,
    /// Robot-frame floor point: forward * floor and left * floor.
    fwd_cm: f32,
    left_cm: f32,
    floor: f32,
    tan: f32,
    light: f32,
    mip: u8,
}

/// The floor pass's view of a ray: 16 bytes, so the hottest loop streams little memory.
#[derive(Clone, Copy)]
struct FloorRay {
    pixel: u32,
    /// Robot-frame floor point, cm.
    fwd_cm: f32,
    left_cm: f32,
    light: f32,
    /// 1 / floor distance: the off-board path's direction and slope without a square root.
    inv_floor: f32,
}

/// Per-frame working memory, kept between frames to avoid reallocating it.
#[derive(Default)]
pub struct Scratch {
    depth: Vec<f32>,
    id: Vec<u8>,
}

/// A band of rows rendered by one thread.
struct Band {
    rows: [u32; 2],
    rays: [usize; 2],
    /// Ranges of `floor_rays` by mip level, so the floor loop hoists each level's parameters.
    levels: Vec<(u8, [usize; 2])>,
}

/// Renders frames of a scene.
pub struct Renderer {
    camera: MirrorCamera,
    field: FieldModel,
    texture: FloorTexture,
    rays: Vec<PixelRay>,
    /// `[forward, left]` of each ray in pixel order: what the objects' early reject reads.
    dirs: Vec<[f32; 2]>,
    floor_rays: Vec<FloorRay>,
    pixel_ray: Vec<u32>,
    bands: Vec<Band>,
    base: RgbImage,
    lighting: Lighting,
    noise: Noise,
    seed: u64,
    spec: SceneSpec,
    goals: Vec<Object>,
    /// Normal samples of the sensor noise (empty when off), a power of two long.
    noise_table: Vec<i8>,
    /// Per frame row, the `[x0, x1)` the mirror covers.
    row_spans: Vec<[u32; 2]>,
    threads: usize,
    /// The hall in the mirror's rim and its glare.
    venue: crate::VenueLayer,
}

#[derive(Clone, Copy)]
struct Acc {
    total: u64,
    visible: u64,
    sx: f64,
    sy: f64,
    /// `[x0, y0, x1, y1]` inclusive of the shown pixels.
    bbox: [u32; 4],
}

impl Default for Acc {
    fn default() -> Self {
        Acc { total: 0, visible: 0, sx: 0.0, sy: 0.0, bbox: [u32::MAX, u32::MAX, 0, 0] }
    }
}

impl Renderer {
    /// Precomputes the rays and floor texture of a scene, rendering on up to `threads` threads.
    pub fn new(scene: &Scene, threads: usize) -> Self {
        let spec = scene.spec.clone();
        let camera = spec.camera.clone();
        let field = scene.field.clone();
        let texture = FloorTexture::build(&field, &spec.wear, spec.tape.as_ref(), spec.seed);
        let [w, h] = camera.frame_size;
        let mut base = RgbImage::new(w, h);
        let mut rays = Vec::new();
        let mut pixel_ray = vec![NO_RAY; (w * h) as usize];
        let venue = crate::VenueLayer::build(&camera, &spec.venue, spec.seed);
        let k0 = texture.texels_per_cm();
        let max_mip = (texture.levels() - 1) as f64;
        for y in 0..h {
            for x in 0..w {
                let px = [f64::from(x), f64::from(y)];
                let o = camera.mirror_offset(px);
                let r = o[0].hypot(o[1]);
                let idx = y * w + x;
                if r < camera.body_radius_px {
                    // The robot's own top plate, with a ring pattern like the 2020 robot's.
                    let shade = if (r as u32 / 12).is_multiple_of(2) { 0 } else { 14 };
                    let i = idx as usize * 3;
                    base.data[i..i + 3].copy_from_slice(&BODY_RGB.map(|c| c + shade));
                    continue;
                }
                if venue.sees_hall(r) {
                    continue;
                }
                let Some(ray) = camera.ray(px) else { continue };
                let d = ray.floor_cm;
                // Footprint of one pixel on the floor: radial derivative and tangential arc.
                let radial = (camera.profile.distance_cm(r + 0.5) - camera.profile.distance_cm(r - 0.5)).abs();
                let footprint = radial.max(d / r.max(1.0)) * k0;
                let mip = footprint.max(1.0).log2().floor().clamp(0.0, max_mip) as u8;
                let light = 1.0 - spec.noise.vignette * (r / camera.radius_px).powi(2);
                pixel_ray[idx as usize] = rays.len() as u32;
                rays.push(PixelRay {
                    pixel: idx,
                    forward: ray.forward as f32,
                    left: ray.left as f32,
                    fwd_cm: (ray.forward * d) as f32,
                    left_cm: (ray.left * d) as f32,
                    floor: d as f32,
                    tan: (camera.height_cm / d) as f32,
                    light: light as f32,
                    mip,
                });
            }
        }
        let threads = threads.clamp(1, 16);
        // Several bands per thread, taken from a shared queue: objects near the robot make some
        // bands far costlier than others.
        let mut bands = split_bands(&rays, w, h, if threads > 1 { threads * 4 } else { 1 });
        // The floor pass walks a copy of each band's rays ordered by mip level (stable, so rows
        // stay in order per level); objects and scratch use the pixel-ordered rays, so that a
        // pixel box reads neighbouring memory.
        let mut floor_rays = Vec::with_capacity(rays.len());
        for band in &mut bands {
            let mut slice = rays[band.rays[0]..band.rays[1]].to_vec();
            slice.sort_by_key(|r| r.mip);
            let mut start = 0;
            while start < slice.len() {
                let level = slice[start].mip;
                let end = start + slice[start..].iter().take_while(|r| r.mip == level).count();
                band.levels.push((level, [floor_rays.len() + start, floor_rays.len() + end]));
                start = end;
            }
            floor_rays.extend(slice.iter().map(|r| FloorRay {
                pixel: r.pixel,
                fwd_cm: r.fwd_cm,
                left_cm: r.left_cm,
                light: r.light,
                inv_floor: 1.0 / r.floor,
            }));
        }
        // The span of each row that the mirror covers (body included): where noise goes.
        let mut row_spans = vec![[0u32, 0u32]; h as usize];
        for (y, span) in row_spans.iter_mut().enumerate() {
            let covered = |x: u32| {
                let o = camera.mirror_offset([f64::from(x), y as f64]);
                o[0].hypot(o[1]) < camera.radius_px
            };
            if let Some(x0) = (0..w).find(|&x| covered(x)) {
                let x1 = (x0..w).rev().find(|&x| covered(x)).unwrap_or(x0);
                *span = [x0, x1 + 1];
            }
        }
        let goals = objects::goals(&field);
        let sigma = spec.noise.sensor_sigma;
        let noise_table = if sigma > 0.0 {
            let mut rng = crate::Rng::new(spec.seed, 0x4015E);
            (0..1 << 16).map(|_| (rng.gauss() * sigma).round().clamp(-127.0, 127.0) as i8).collect()
        } else {
            Vec::new()
        };
        Renderer {
            camera,
            field,
            texture,
            dirs: rays.iter().map(|r| [r.forward, r.left]).collect(),
            rays,
            floor_rays,
            pixel_ray,
            bands,
            base,
            lighting: spec.lighting.clone(),
            noise: spec.noise.clone(),
            seed: spec.seed,
            spec,
            goals,
            noise_table,
            row_spans,
            threads,
            venue,
        }
    }

    /// The camera the renderer draws through (the exact forward model).
    pub fn camera(&self) -> &MirrorCamera {
        &self.camera
    }

    /// The field it draws.
    pub fn field(&self) -> &FieldModel {
        &self.field
    }

    /// The objects of a frame: goals, ball, robots, hands.
    fn objects(&self, state: &SceneState) -> Vec<Object> {
        let mut out = if state.goals_hidden { Vec::new() } else { self.goals.clone() };
        if let Some(b) = state.ball {
            out.push(Object {
                kind: ObjectKind::Ball,
                shape: Shape::Sphere { c: [b[0], b[1], BALL_RADIUS_CM], r: BALL_RADIUS_CM },
                rgb: BALL_RGB,
                rgb2: BALL_RGB,
                field_xy: b,
                bound_c: b,
                bound_r: BALL_RADIUS_CM,
                top_z: 2.0 * BALL_RADIUS_CM,
            });
        }
        for (i, (p, spec)) in state.robots.iter().zip(&self.spec.robots).enumerate() {
            let rgb = spec.rgb.map(f32::from);
            out.push(Object {
                kind: ObjectKind::Robot(i),
                shape: Shape::Cylinder { c: *p, r: spec.radius_cm, z0: 0.0, z1: spec.height_cm },
                rgb,
                rgb2: rgb.map(|v| (v * 1.15).min(255.0)),
                field_xy: *p,
                bound_c: *p,
                bound_r: spec.radius_cm,
                top_z: spec.height_cm,
            });
        }
        for &(i, p) in &state.hands {
            let spec = &self.spec.hands[i];
            let rgb = spec.rgb.map(f32::from);
            out.push(Object {
                kind: ObjectKind::Hand(i),
                shape: Shape::Cylinder { c: p, r: spec.radius_cm, z0: spec.bottom_cm, z1: 1.0e4 },
                rgb,
                rgb2: rgb,
                field_xy: p,
                bound_c: p,
                bound_r: spec.radius_cm,
                top_z: 1.0e4,
            });
        }
        out
    }

    /// Renders one frame and its ground truth (without line points: see
    /// [`super::truth::line_points`]).
    pub fn render(&self, state: &SceneState, scratch: &mut Scratch) -> (RgbImage, FrameTruth) {
        let objects = self.objects(state);
        let n = self.rays.len();
        scratch.depth.resize(n, 0.0);
        scratch.id.resize(n, 0);
        let mut img = self.base.clone();
        let w = self.camera.frame_size[0] as usize;
        let boxes: Vec<Option<[u32; 4]>> = objects.iter().map(|o| self.pixel_box(state, o)).collect();
        let mut accs = vec![Acc::default(); objects.len()];

        // Hand each band its rows of the image and its rays' scratch.
        let mut img_rest: &mut [u8] = &mut img.data;
        let mut depth_rest: &mut [f32] = &mut scratch.depth;
        let mut id_rest: &mut [u8] = &mut scratch.id;
        let mut jobs = Vec::new();
        let mut row_at = 0u32;
        let mut ray_at = 0usize;
        for band in &self.bands {
            let (a, b) = std::mem::take(&mut img_rest).split_at_mut((band.rows[1] - row_at) as usize * w * 3);
            img_rest = b;
            let take = band.rays[1] - ray_at;
            let (d, dr) = std::mem::take(&mut depth_rest).split_at_mut(take);
            depth_rest = dr;
            let (i, ir) = std::mem::take(&mut id_rest).split_at_mut(take);
            id_rest = ir;
            jobs.push((jobs.len(), band, a, d, i));
            row_at = band.rows[1];
            ray_at = band.rays[1];
        }
        let mut results: Vec<(usize, Vec<Acc>)> = if self.threads == 1 {
            jobs.into_iter().map(|(n, b, a, d, i)| (n, self.render_band(state, &objects, &boxes, b, a, d, i))).collect()
        } else {
            let queue = std::sync::Mutex::new(jobs);
            std::thread::scope(|s| {
                let handles: Vec<_> = (0..self.threads)
                    .map(|_| {
                        let (objects, boxes, queue) = (&objects, &boxes, &queue);
                        s.spawn(move || {
                            let mut done = Vec::new();
                            loop {
                                let job = queue.lock().map(|mut q| q.pop()).unwrap_or(None);
                                let Some((n, b, a, d, i)) = job else { break };
                                done.push((n, self.render_band(state, objects, boxes, b, a, d, i)));
                            }
                            done
                        })
                    })
                    .collect();
                handles.into_iter().flat_map(|h| h.join().unwrap_or_default()).collect()
            })
        };
        // Merge in band order, so sums do not depend on which thread finished first.
        results.sort_by_key(|(n, _)| *n);
        for (_, band) in results {
            for (acc, b) in accs.iter_mut().zip(band) {
                acc.total += b.total;
                acc.visible += b.visible;
                acc.sx += b.sx;
                acc.sy += b.sy;
                acc.bbox = [
                    acc.bbox[0].min(b.bbox[0]),
                    acc.bbox[1].min(b.bbox[1]),
                    acc.bbox[2].max(b.bbox[2]),
                    acc.bbox[3].max(b.bbox[3]),
                ];
            }
        }
        self.venue.apply(&mut img, state.pose.heading_deg, state.light);
        if self.noise.blur_px > 0 {
            box_blur(&mut img, &self.camera, self.noise.blur_px);
        }
        if self.noise.jpeg_quality > 0 {
            let codec = omicam_core::jpeg::PureRustJpeg;
            if let Ok(decoded) = codec.encode(&img, self.noise.jpeg_quality).and_then(|b| codec.decode(&b)) {
                img = decoded;
            }
        }
        let truth = self.truth(state, &objects, &accs);
        (img, truth)
    }

    fn truth(&self, state: &SceneState, objects: &[Object], accs: &[Acc]) -> FrameTruth {
        let mut robot_n = 0;
        let objects = objects
            .iter()
            .zip(accs)
            .map(|(o, a)| {
                let rel = state.pose.robot_from_field(o.field_xy);
                let id = match o.kind {
                    ObjectKind::Robot(i) => {
                        robot_n += 1;
                        format!("robot{i}")
                    }
                    ObjectKind::Hand(i) => format!("hand{i}"),
                    _ => o.kind.class().to_string(),
                };
                ObjectTruth {
                    class: o.kind.class().to_string(),
                    id,
                    field_xy_cm: o.field_xy,
                    robot_xy_cm: rel,
                    distance_cm: rel[0].hypot(rel[1]),
                    bearing_deg: coords::bearing_deg(rel[0], rel[1]),
                    centroid_px: (a.visible > 0).then(|| [a.sx / a.visible as f64, a.sy / a.visible as f64]),
                    bbox_px: (a.visible > 0)
                        .then(|| [a.bbox[0], a.bbox[1], a.bbox[2] - a.bbox[0] + 1, a.bbox[3] - a.bbox[1] + 1]),
                    pixels: a.visible,
                    visible_fraction: if a.total > 0 { a.visible as f64 / a.total as f64 } else { 0.0 },
                }
            })
            .collect();
        FrameTruth {
            frame: state.frame,
            time_s: state.time_s,
            pose: state.pose,
            odometry: state.odometry,
            imu_heading_deg: state.imu_heading_deg,
            kidnapped: state.kidnapped,
            camera: self.camera.clone(),
            objects,
            line_points: Vec::new(),
        }
    }

    /// A pixel box that holds every ray that can meet the object, or `None` if none can.
    fn pixel_box(&self, state: &SceneState, o: &Object) -> Option<[u32; 4]> {
        let cam = &self.camera;
        let [w, h] = cam.frame_size;
        let rel = state.pose.robot_from_field(o.bound_c);
        let dist = rel[0].hypot(rel[1]);
        let r_edge = cam.radius_px;
        let full = Some([0, 0, w, h]);
        if dist <= o.bound_r + 1e-6 {
            return full;
        }
        let near = dist - o.bound_r;
        let [d_body, d_edge] = cam.floor_range_cm();
        if near >= d_edge {
            return None;
        }
        let hgt = cam.height_cm;
        let r_min = if near <= d_body { cam.body_radius_px } else { cam.profile.radius_px(near, r_edge)? };
        // A ray that meets the object at height z <= top, at most `far` away, lands on the floor
        // at most far * h / (h - top) away; rays landing farther pass over it.
        let far = dist + o.bound_r;
        let r_max = if o.top_z >= hgt {
            r_edge
        } else {
            let d = far * hgt / (hgt - o.top_z);
            if d >= d_edge { r_edge } else { cam.profile.radius_px(d, r_edge).unwrap_or(r_edge) }
        };
        let half = (o.bound_r / dist).clamp(-1.0, 1.0).asin();
        let bearing = rel[1].atan2(rel[0]);
        let mut angles = vec![bearing - half, bearing + half];
        for q in -4..=4 {
            let a = f64::from(q) * std::f64::consts::FRAC_PI_2;
            if a > bearing - half && a < bearing + half {
                angles.push(a);
            }
        }
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for a in angles {
            for r in [r_min, r_max] {
                let (dx, dy) = coords::image_from_robot_direction(a.cos(), a.sin(), r);
                x0 = x0.min(dx);
                x1 = x1.max(dx);
                y0 = y0.min(dy);
                y1 = y1.max(dy);
            }
        }
        let (mut bx0, mut by0, mut bx1, mut by1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for c in [[x0, y0], [x1, y0], [x0, y1], [x1, y1]] {
            let p = cam.frame_px(c);
            bx0 = bx0.min(p[0]);
            bx1 = bx1.max(p[0]);
            by0 = by0.min(p[1]);
            by1 = by1.max(p[1]);
        }
        let clamp = |v: f64, hi: u32| v.clamp(0.0, f64::from(hi)) as u32;
        Some([clamp(bx0 - 2.0, w), clamp(by0 - 2.0, h), clamp(bx1 + 3.0, w), clamp(by1 + 3.0, h)])
    }

    #[allow(clippy::too_many_arguments)]
    fn render_band(
        &self,
        state: &SceneState,
        objects: &[Object],
        boxes: &[Option<[u32; 4]>],
        band: &Band,
        img: &mut [u8],
        depth: &mut [f32],
        id: &mut [u8],
    ) -> Vec<Acc> {
        let w = self.camera.frame_size[0] as usize;
        let row0 = band.rows[0] as usize;
        let rays = &self.rays[band.rays[0]..band.rays[1]];
        let (s, c) = state.pose.heading_deg.to_radians().sin_cos();
        let (s, c) = (s as f32, c as f32);
        let (px, py) = (state.pose.x_cm as f32, state.pose.y_cm as f32);
        let hgt = self.camera.height_cm as f32;
        let [hx, hy] = self.field.half_board();
        let (hx, hy) = (hx as f32, hy as f32);
        let lit = &self.lighting;
        let level = (state.light) as f32;
        let cast = [0, 1, 2].map(|k| (lit.cast[k] * state.colour_gain[k]) as f32);
        let (gs, gc) = lit.gradient_deg.to_radians().sin_cos();
        let grad = [(gc * lit.gradient) as f32 / hx, (gs * lit.gradient) as f32 / hx];
        let walls = self.field.walls.as_ref().map(|w| (w.height_cm as f32, w.rgb.map(f32::from)));
        let hall = self.field.colours.hall.map(f32::from);
        let kc = [level * cast[0], level * cast[1], level * cast[2]];
        // Float-to-u8 casts saturate, so no clamping is needed.
        let shade = |rgb: [f32; 3], light: f32, x: f32, y: f32| -> [u8; 3] {
            let k = light * (1.0 + grad[0] * x + grad[1] * y);
            [(rgb[0] * k * kc[0]) as u8, (rgb[1] * k * kc[1]) as u8, (rgb[2] * k * kc[2]) as u8]
        };
        let base = row0 * w * 3;
        // What a ray meets beyond the board: the wall, or the hall above it.
        let off_board = |tan: f32, ux: f32, uy: f32| -> ([f32; 3], f32, f32, f32) {
            let (tx, ty) = (distance_to_edge(px, ux, hx), distance_to_edge(py, uy, hy));
            let exit = tx.min(ty).max(0.0);
            let z = hgt - exit * tan;
            match walls {
                Some((wh, wrgb)) if z <= wh => (wrgb, exit, px + ux * exit, py + uy * exit),
                _ => (hall, f32::INFINITY, px + ux * exit, py + uy * exit),
            }
        };
        // Horizontal distance at which a ray meets the floor or a wall (infinite above walls).
        let env_depth = |r: &PixelRay| -> f32 {
            let fx = px + c * r.fwd_cm - s * r.left_cm;
            let fy = py + s * r.fwd_cm + c * r.left_cm;
            if fx.abs() < hx && fy.abs() < hy {
                r.floor
            } else {
                off_board(r.tan, c * r.forward - s * r.left, s * r.forward + c * r.left).1
            }
        };

        // Floor, walls and hall, one mip level at a time, in chunks: first the arithmetic for a
        // chunk (branch-free, so the compiler vectorises it), then the texel fetches and stores.
        const CHUNK: usize = 64;
        let mut tex_idx = [0u32; CHUNK];
        let mut gain = [0f32; CHUNK];
        for &(level, [a, b]) in &band.levels {
            let tex = self.texture.level(level);
            let (k, tiles_w, w1, h1, half) = tex.params();
            for chunk in self.floor_rays[a..b].chunks(CHUNK) {
                for (i, r) in chunk.iter().enumerate() {
                    let fx = px + c * r.fwd_cm - s * r.left_cm;
                    let fy = py + s * r.fwd_cm + c * r.left_cm;
                    let inside = fx.abs() < hx && fy.abs() < hy;
                    let ti = ((fx + half[0]) * k).clamp(0.0, w1) as u32;
                    let tj = ((half[1] - fy) * k).clamp(0.0, h1) as u32;
                    let tile = ((((tj >> 2) * tiles_w + (ti >> 2)) << 4) | ((tj & 3) << 2)) | (ti & 3);
                    tex_idx[i] = if inside { tile } else { u32::MAX };
                    gain[i] = r.light * (1.0 + grad[0] * fx + grad[1] * fy);
                }
                for (i, r) in chunk.iter().enumerate() {
                    let o = r.pixel as usize * 3 - base;
                    let px_out = &mut img[o..o + 3];
                    if tex_idx[i] != u32::MAX {
                        let t = tex.texel(tex_idx[i]);
                        let g = gain[i];
                        px_out[0] = (f32::from(t[0]) * g * kc[0]) as u8;
                        px_out[1] = (f32::from(t[1]) * g * kc[1]) as u8;
                        px_out[2] = (f32::from(t[2]) * g * kc[2]) as u8;
                    } else {
                        let (f, l) = (r.fwd_cm * r.inv_floor, r.left_cm * r.inv_floor);
                        let (rgb, _, x, y) = off_board(hgt * r.inv_floor, c * f - s * l, s * f + c * l);
                        px_out.copy_from_slice(&shade(rgb, r.light, x, y));
                    }
                }
            }
        }
        depth.fill(f32::INFINITY);
        id.fill(0);

        // Raised objects, nearest wins.
        let mut accs = vec![Acc::default(); objects.len()];
        let (row_lo, row_hi) = (band.rows[0], band.rows[1]);
        let origin = [state.pose.x_cm, state.pose.y_cm, self.camera.height_cm];
        let (sd, cd) = state.pose.heading_deg.to_radians().sin_cos();
        for (oi, (obj, bx)) in objects.iter().zip(boxes).enumerate() {
            let Some([x0, y0, x1, y1]) = *bx else { continue };
            // The bounding circle in the robot frame: most pixels of the box are rays that pass
            // beside it, rejected with two products before any 3D work.
            let rel = state.pose.robot_from_field(obj.bound_c);
            let (cx, cy, br) = (rel[0] as f32, rel[1] as f32, obj.bound_r as f32 * 1.001 + 0.01);
            for y in y0.max(row_lo)..y1.min(row_hi) {
                for x in x0..x1 {
                    let ri = self.pixel_ray[y as usize * w + x as usize];
                    if ri == NO_RAY {
                        continue;
                    }
                    let [f, l] = self.dirs[ri as usize];
                    let along = f * cx + l * cy;
                    let across = f * cy - l * cx;
                    if along < -br || across.abs() > br {
                        continue;
                    }
                    let k = ri as usize - band.rays[0];
                    let r = &rays[k];
                    let (f, l) = (f64::from(r.forward), f64::from(r.left));
                    let ray = Ray { o: origin, u: [cd * f - sd * l, sd * f + cd * l], tan: f64::from(r.tan) };
                    let Some(hit) = obj.intersect(&ray) else { continue };
                    let hs = hit.s as f32;
                    if hs >= env_depth(r) {
                        continue;
                    }
                    accs[oi].total += u64::from(hit.primary);
                    if hs < depth[k] {
                        depth[k] = hs;
                        // Bit 7 marks a secondary surface (a goal's outside): it hides what is
                        // behind but is not counted as showing the object.
                        id[k] = (oi + 1) as u8 | if hit.primary { 0 } else { 0x80 };
                        let o = r.pixel as usize * 3 - base;
                        img[o..o + 3].copy_from_slice(&shade(hit.rgb, r.light, hit.xy[0] as f32, hit.xy[1] as f32));
                    }
                }
            }
        }

        // Sensor noise over each row's mirror span: a seeded offset per row into the renderer's
        // table of normal samples, so threads do not change the result.
        let table = &self.noise_table;
        if !table.is_empty() {
            for y in row_lo..row_hi {
                let [x0, x1] = self.row_spans[y as usize];
                let row = (y as usize - row0) * w * 3;
                let out = &mut img[row + x0 as usize * 3..row + x1 as usize * 3];
                let room = table.len().saturating_sub(out.len()).max(1);
                let seed = crate::Rng::new(self.seed, state.frame.wrapping_mul(1 << 20) + u64::from(y)).next_u64();
                let start = (seed % room as u64) as usize;
                for (v, &n) in out.iter_mut().zip(&table[start..]) {
                    *v = v.saturating_add_signed(n);
                }
            }
        }
        // Which pixels each object finally shows.
        for (oi, bx) in boxes.iter().enumerate() {
            let Some([x0, y0, x1, y1]) = *bx else { continue };
            let a = &mut accs[oi];
            for y in y0.max(row_lo)..y1.min(row_hi) {
                for x in x0..x1 {
                    let ri = self.pixel_ray[y as usize * w + x as usize];
                    if ri != NO_RAY && usize::from(id[ri as usize - band.rays[0]]) == oi + 1 {
                        a.visible += 1;
                        a.sx += f64::from(x);
                        a.sy += f64::from(y);
                        a.bbox = [a.bbox[0].min(x), a.bbox[1].min(y), a.bbox[2].max(x), a.bbox[3].max(y)];
                    }
                }
            }
        }
        accs
    }
}

/// Distance along a unit direction component `u` from coordinate `p` to the board edge at
/// `±half` (infinite when the ray runs parallel to it).
#[inline]
fn distance_to_edge(p: f32, u: f32, half: f32) -> f32 {
    if u > 0.0 {
        (half - p) / u
    } else if u < 0.0 {
        (-half - p) / u
    } else {
        f32::INFINITY
    }
}

/// Splits the rays into `threads` bands of whole rows with about equal numbers of rays.
fn split_bands(rays: &[PixelRay], width: u32, height: u32, threads: usize) -> Vec<Band> {
    let mut bands = Vec::new();
    let per = rays.len().div_ceil(threads).max(1);
    let (mut start_row, mut start_ray) = (0u32, 0usize);
    while bands.len() + 1 < threads && start_ray + per < rays.len() {
        let mut i = start_ray + per;
        // Extend to the end of that ray's row so a band owns whole rows.
        let row = rays[i].pixel / width;
        while i < rays.len() && rays[i].pixel / width == row {
            i += 1;
        }
        bands.push(Band { rows: [start_row, row + 1], rays: [start_ray, i], levels: Vec::new() });
        start_row = row + 1;
        start_ray = i;
    }
    bands.push(Band { rows: [start_row, height], rays: [start_ray, rays.len()], levels: Vec::new() });
    bands
}

/// Box blur of the mirror's bounding square, as out-of-focus optics would blur it.
fn box_blur(img: &mut RgbImage, cam: &MirrorCamera, radius: u32) {
    let (w, h) = (img.width as i64, img.height as i64);
    let r = radius as i64;
    let x0 = ((cam.centre_px[0] - cam.radius_px) as i64 - 2).clamp(0, w);
    let x1 = ((cam.centre_px[0] + cam.radius_px) as i64 + 3).clamp(0, w);
    let y0 = ((cam.centre_px[1] - cam.radius_px) as i64 - 2).clamp(0, h);
    let y1 = ((cam.centre_px[1] + cam.radius_px) as i64 + 3).clamp(0, h);
    if x1 - x0 < 2 || y1 - y0 < 2 {
        return;
    }
    let n = (2 * r + 1) as u32;
    let mut line = Vec::new();
    // Horizontal pass.
    for y in y0..y1 {
        let row = (y * w * 3) as usize;
        line.clear();
        line.extend_from_slice(&img.data[row + (x0 * 3) as usize..row + (x1 * 3) as usize]);
        let len = (x1 - x0) as usize;
        for x in 0..len as i64 {
            for ch in 0..3 {
                let mut acc = 0u32;
                for dx in -r..=r {
                    let xi = (x + dx).clamp(0, len as i64 - 1) as usize;
                    acc += u32::from(line[xi * 3 + ch]);
                }
                img.data[row + ((x0 + x) * 3) as usize + ch] = ((acc + n / 2) / n) as u8;
            }
        }
    }
    // Vertical pass.
    let len = (y1 - y0) as usize;
    for x in x0..x1 {
        line.clear();
        for y in y0..y1 {
            let o = ((y * w + x) * 3) as usize;
            line.extend_from_slice(&img.data[o..o + 3]);
        }
        for y in 0..len as i64 {
            for ch in 0..3 {
                let mut acc = 0u32;
                for dy in -r..=r {
                    let yi = (y + dy).clamp(0, len as i64 - 1) as usize;
                    acc += u32::from(line[yi * 3 + ch]);
                }
                img.data[(((y0 + y) * w + x) * 3) as usize + ch] = ((acc + n / 2) / n) as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn render_with(edit: impl FnOnce(&mut SceneSpec)) -> (RgbImage, FrameTruth) {
        let mut spec = Scene::load("centre-still").unwrap().spec;
        spec.noise.sensor_sigma = 0.0;
        edit(&mut spec);
        let scene = Scene::from_spec(spec, "test").unwrap();
        Renderer::new(&scene, 2).render(scene.state(0), &mut Scratch::default())
    }

    fn channel_means(img: &RgbImage) -> [f64; 3] {
        let mut sum = [0u64; 3];
        for p in img.data.chunks_exact(3) {
            for c in 0..3 {
                sum[c] += u64::from(p[c]);
            }
        }
        let n = (img.data.len() / 3) as f64;
        sum.map(|s| s as f64 / n)
    }

    fn roughness(img: &RgbImage) -> u64 {
        img.data.windows(4).map(|w| u64::from(w[0].abs_diff(w[3]))).sum()
    }

    #[test]
    fn realism_knobs_do_what_they_say() {
        let (base, base_truth) = render_with(|_| {});
        let m = channel_means(&base);
        let (cast, _) = render_with(|s| s.lighting.cast = [1.2, 1.0, 0.8]);
        let mc = channel_means(&cast);
        assert!(mc[0] > m[0] * 1.1 && mc[2] < m[2] * 0.9 && (mc[1] - m[1]).abs() < 0.5, "{m:?} -> {mc:?}");
        let (dim, _) = render_with(|s| s.lighting.level = 0.5);
        let md = channel_means(&dim);
        assert!((md[1] / m[1] - 0.5).abs() < 0.05, "{m:?} -> {md:?}");
        let (blur, _) = render_with(|s| s.noise.blur_px = 2);
        assert!(roughness(&blur) * 10 < roughness(&base) * 8);
        let (jpeg, _) = render_with(|s| s.noise.jpeg_quality = 50);
        assert!(jpeg != base);
        let psnr = omicam_core::jpeg::psnr(&base, &jpeg);
        assert!(psnr > 28.0 && psnr < 60.0, "{psnr}");
        let (noisy, _) = render_with(|s| s.noise.sensor_sigma = 4.0);
        assert!(roughness(&noisy) > roughness(&base));
        // Moving the mirror centre moves what the camera sees, and the truth follows.
        let (_, moved) = render_with(|s| s.camera.centre_px = [651.0, 355.0]);
        let (a, b) = (base_truth.object("ball").unwrap(), moved.object("ball").unwrap());
        let (ca, cb) = (a.centroid_px.unwrap(), b.centroid_px.unwrap());
        assert!((cb[0] - ca[0] - 8.0).abs() < 0.3 && (cb[1] - ca[1] + 6.0).abs() < 0.3, "{ca:?} -> {cb:?}");
        // An ellipse squeezes the image across its major axis.
        let (_, squeezed) = render_with(|s| s.camera.ellipse_ratio = 0.95);
        let cs = squeezed.object("ball").unwrap().centroid_px.unwrap();
        assert!((cs[0] - ca[0]).abs() < 0.3 && (cs[1] - 361.0).abs() < (ca[1] - 361.0).abs(), "{ca:?} -> {cs:?}");
    }

    #[test]
    fn a_robot_in_front_of_the_ball_hides_it() {
        let (_, open) = render_with(|_| {});
        let (_, hidden) = render_with(|s| {
            s.robots.push(crate::OtherRobot {
                path: crate::PathSpec { waypoints: vec![[22.0, 10.0]], speed_cm_s: 0.0, looped: true },
                radius_cm: 9.0,
                height_cm: 18.0,
                rgb: [40, 40, 46],
            })
        });
        assert!(open.object("ball").unwrap().visible_fraction > 0.99);
        let ball = hidden.object("ball").unwrap();
        assert!(ball.visible_fraction < 0.5, "{ball:?}");
        assert!(hidden.object("robot").unwrap().visible_fraction > 0.99);
    }
}
