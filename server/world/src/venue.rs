//! What a venue adds to a picture that a clean field does not have: the hall seen above the
//! horizon in the mirror's outer ring (ceiling lights, walls, banners, people), and the mirror's
//! own specular glare. Both are fixed in the camera (the glare) or in the hall (the rest), not on
//! the floor, so they are painted per pixel after the floor and objects.

use serde::{Deserialize, Serialize};

use crate::MirrorCamera;
use omicam_core::frame::RgbImage;

/// How the hall beyond the field looks in the mirror's outer ring.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HallKind {
    /// No hall in view: every pixel of the mirror sees the floor (the field's plain hall colour
    /// shows only above walls lower than the camera).
    #[default]
    Plain,
    /// A busy hall: ceiling lights, walls, coloured banners and people.
    Busy,
}

/// A venue's imperfections (`[venue]` in a scene); every key defaults to off.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Venue {
    /// What the mirror's outer ring shows above the horizon.
    pub hall: HallKind,
    /// Where the horizon is, as a share of the mirror's radius: pixels beyond it see the hall
    /// (0 = none; the 2020 mirror's was about 0.92).
    pub horizon_share: f64,
    /// Strength of the mirror's specular glare, 0 (none) to 1 (white at its centre).
    pub glare: f64,
    /// Where the glare sits on the mirror, degrees from the robot's front, counter-clockwise.
    pub glare_bearing_deg: f64,
    /// The robot's own cables hanging into view around its body (red, black, orange and white,
    /// a few centimetres long): what the 2020 robot's camera saw around its mount.
    pub cables: u32,
}

impl Venue {
    /// Checks the keys; the error names the key and what was expected.
    pub fn validate(&self) -> Result<(), String> {
        if !(0.0..1.0).contains(&self.horizon_share) {
            return Err(format!("venue.horizon_share: expected 0 to below 1, got {}", self.horizon_share));
        }
        if !(0.0..=1.0).contains(&self.glare) {
            return Err(format!("venue.glare: expected 0 to 1, got {}", self.glare));
        }
        if !self.glare_bearing_deg.is_finite() {
            return Err("venue.glare_bearing_deg: expected a finite angle".into());
        }
        if self.cables > 16 {
            return Err(format!("venue.cables: expected at most 16, got {}", self.cables));
        }
        Ok(())
    }
}

/// One pixel of the hall ring: its bearing from the robot's front and how far above the
/// horizon it looks (0 at the horizon, 1 at the mirror's rim).
#[derive(Debug, Clone, Copy)]
struct HallPixel {
    pixel: u32,
    bearing_rad: f32,
    up: f32,
}

/// The venue's per-pixel layer for one camera.
#[derive(Debug, Clone, Default)]
pub struct VenueLayer {
    horizon_px: Option<f64>,
    hall: Vec<HallPixel>,
    /// Pixel and how far toward white it goes.
    glare: Vec<(u32, f32)>,
    /// Pixel and colour of the robot's own cables, fixed in the picture.
    cables: Vec<(u32, [u8; 3])>,
}

impl VenueLayer {
    /// The layer `venue` makes for `camera`; `seed` places the cables.
    pub fn build(camera: &MirrorCamera, venue: &Venue, seed: u64) -> Self {
        let horizon_px = (venue.hall == HallKind::Busy && venue.horizon_share > 0.0)
            .then_some(venue.horizon_share * camera.radius_px);
        let [w, h] = camera.frame_size;
        let mut layer = VenueLayer { horizon_px, ..VenueLayer::default() };
        for y in 0..h {
            for x in 0..w {
                let o = camera.mirror_offset([f64::from(x), f64::from(y)]);
                let r = o[0].hypot(o[1]);
                if r >= camera.radius_px {
                    continue;
                }
                // Image up is the robot's front, image left its left.
                let bearing = (-o[0]).atan2(-o[1]);
                let pixel = y * w + x;
                if let Some(hz) = horizon_px
                    && r >= hz
                {
                    let up = ((r - hz) / (camera.radius_px - hz)) as f32;
                    layer.hall.push(HallPixel { pixel, bearing_rad: bearing as f32, up });
                }
                if venue.glare > 0.0 {
                    // An arc along the rim, brightest at its middle.
                    let da =
                        omicam_core::coords::heading_diff_deg(bearing.to_degrees(), venue.glare_bearing_deg) / 22.0;
                    let dr = (camera.radius_px - r) / (0.12 * camera.radius_px);
                    let g = venue.glare * (-(da * da) - dr * dr).exp();
                    if g > 0.02 {
                        layer.glare.push((pixel, g as f32));
                    }
                }
            }
        }
        layer.cables = cables(camera, venue.cables, seed);
        layer
    }

    /// Whether the pixel `r_px` from the mirror's centre sees the hall, not the floor.
    pub fn sees_hall(&self, r_px: f64) -> bool {
        self.horizon_px.is_some_and(|hz| r_px >= hz)
    }

    /// Paints the hall (turned by the robot's heading, lit by `light`) and the glare over `img`.
    pub fn apply(&self, img: &mut RgbImage, heading_deg: f64, light: f64) {
        let turn = heading_deg.to_radians() as f32;
        let light = light as f32;
        for p in &self.hall {
            let rgb = busy_hall(p.bearing_rad + turn, p.up);
            let i = p.pixel as usize * 3;
            for (k, v) in rgb.iter().enumerate() {
                img.data[i + k] = (v * light).min(255.0) as u8;
            }
        }
        for &(pixel, rgb) in &self.cables {
            let i = pixel as usize * 3;
            for (k, v) in rgb.iter().enumerate() {
                img.data[i + k] = (f32::from(*v) * light).min(255.0) as u8;
            }
        }
        for &(pixel, g) in &self.glare {
            let i = pixel as usize * 3;
            for (k, white) in [255.0f32, 253.0, 246.0].into_iter().enumerate() {
                let v = f32::from(img.data[i + k]);
                img.data[i + k] = (v + (white - v) * g) as u8;
            }
        }
    }
}

/// `n` cables from the body's edge outward, each a bent stroke 3-5 px wide and 30-90 px long.
fn cables(camera: &MirrorCamera, n: u32, seed: u64) -> Vec<(u32, [u8; 3])> {
    const COLOURS: [[u8; 3]; 4] = [[190, 40, 32], [28, 28, 32], [225, 110, 35], [205, 205, 200]];
    let [w, h] = camera.frame_size;
    let mut out = Vec::new();
    for k in 0..n {
        let mut rng = crate::Rng::new(seed, 0xCAB1E + u64::from(k));
        let colour = COLOURS[k as usize % COLOURS.len()];
        let (mut a, len) = (rng.range(0.0, std::f64::consts::TAU), rng.range(30.0, 90.0));
        let (bend, half) = (rng.range(-0.012, 0.012), rng.range(1.5, 2.5));
        let mut r = camera.body_radius_px - 2.0;
        let mut t = 0.0;
        while t < len {
            // Along the stroke one pixel at a time, a little across it each way.
            let [cx, cy] = camera.centre_px;
            let (dx, dy) = (a.cos(), a.sin());
            for across in -(half.ceil() as i32)..=half.ceil() as i32 {
                let (x, y) = (cx + dx * r - dy * f64::from(across), cy + dy * r + dx * f64::from(across));
                if f64::from(across).abs() <= half && x >= 0.0 && y >= 0.0 && x < f64::from(w) && y < f64::from(h) {
                    out.push(((y as u32) * w + x as u32, colour));
                }
            }
            r += 1.0;
            a += bend;
            t += 1.0;
        }
    }
    out
}

/// A small integer hash, so a sector of the hall keeps its look from frame to frame.
fn hash(n: i32) -> u32 {
    let mut x = n as u32 ^ 0x9E37_79B9;
    x = x.wrapping_mul(0x85EB_CA6B);
    x ^= x >> 13;
    x = x.wrapping_mul(0xC2B2_AE35);
    x ^ (x >> 16)
}

/// The busy hall at field azimuth `az` (radians) and height `up` above the horizon (0 to 1):
/// the crowd and the hall's walls low, banners in the middle, the ceiling and its lights high.
fn busy_hall(az: f32, up: f32) -> [f32; 3] {
    let turns = az / std::f32::consts::TAU;
    let sector = |n: f32| {
        let a = turns * n;
        (hash(a.floor() as i32), a - a.floor())
    };
    if up > 0.62 {
        // The ceiling: light fittings in rows, bright and unsaturated, between grey panels.
        let (h, f) = sector(40.0);
        if h % 3 == 0 && (0.3..0.7).contains(&f) && up > 0.75 {
            return [255.0, 252.0, 238.0];
        }
        let g = 165.0 + (h % 40) as f32;
        return [g, g, g * 1.02];
    }
    if up > 0.3 {
        // Walls and banners, a sector each.
        let (h, _) = sector(16.0);
        return match h % 9 {
            0 => [205.0, 55.0, 40.0],
            1 => [225.0, 195.0, 55.0],
            2 => [45.0, 75.0, 170.0],
            3 | 4 => [228.0, 228.0, 222.0],
            _ => {
                let g = 95.0 + (h % 50) as f32;
                [g, g * 0.98, g * 0.95]
            }
        };
    }
    // The crowd: people in darker clothes, a few bright shirts.
    let (h, _) = sector(90.0);
    match h % 7 {
        0 => [190.0, 190.0, 185.0],
        1 => [150.0, 45.0, 40.0],
        _ => {
            let g = 35.0 + (h % 45) as f32;
            [g * 1.05, g, g * 0.95]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_busy_hall_fills_the_ring_beyond_the_horizon_and_turns_with_the_robot() {
        let camera = MirrorCamera::default();
        let venue = Venue { hall: HallKind::Busy, horizon_share: 0.9, ..Venue::default() };
        let layer = VenueLayer::build(&camera, &venue, 1);
        assert!(layer.sees_hall(0.95 * camera.radius_px) && !layer.sees_hall(0.85 * camera.radius_px));
        let ring = std::f64::consts::PI * (1.0 - 0.81) * camera.radius_px * camera.radius_px;
        // The frame clips the top and bottom of the ring; nothing else is taken out of it.
        let n = layer.hall.len() as f64;
        assert!(n <= ring * 1.01 && n > 0.85 * ring, "{n} pixels for a ring of {ring:.0}");
        let [w, h] = camera.frame_size;
        let mut a = RgbImage::new(w, h);
        let mut b = RgbImage::new(w, h);
        layer.apply(&mut a, 0.0, 1.0);
        layer.apply(&mut b, 90.0, 1.0);
        let moved = a.data.iter().zip(&b.data).filter(|(x, y)| x != y).count();
        assert!(moved > 1000, "the hall is fixed in the venue, so it turns in the picture: {moved} bytes moved");
        let bright = layer.hall.iter().filter(|p| a.data[p.pixel as usize * 3] > 240).count();
        assert!(bright > 100, "ceiling lights: {bright} pixels");
    }

    #[test]
    fn glare_whitens_an_arc_at_the_rim_where_it_is_put_and_nothing_else() {
        let camera = MirrorCamera::default();
        let venue = Venue { glare: 0.9, glare_bearing_deg: 90.0, ..Venue::default() };
        let layer = VenueLayer::build(&camera, &venue, 1);
        let [w, h] = camera.frame_size;
        let mut img = RgbImage::new(w, h);
        layer.apply(&mut img, 0.0, 1.0);
        // 90 degrees is the robot's left: image left of the centre, at the rim.
        let [cx, cy] = camera.centre_px;
        let at = |x: f64, y: f64| img.pixel(x.round() as u32, y.round() as u32);
        assert!(at(cx - 0.99 * camera.radius_px, cy)[0] > 200, "{:?}", at(cx - 0.99 * camera.radius_px, cy));
        assert_eq!(at(cx + 0.99 * camera.radius_px, cy), [0, 0, 0], "the other side is untouched");
        assert_eq!(at(cx - 0.5 * camera.radius_px, cy), [0, 0, 0], "inside the mirror is untouched");
        assert!(Venue { glare: 1.5, ..Venue::default() }.validate().is_err_and(|e| e.contains("venue.glare")));
    }

    #[test]
    fn cables_hang_from_the_body_into_the_floor_and_stay_put() {
        let camera = MirrorCamera::default();
        let venue = Venue { cables: 4, ..Venue::default() };
        let layer = VenueLayer::build(&camera, &venue, 7);
        assert!(layer.cables.len() > 4 * 30 * 3, "{} cable pixels", layer.cables.len());
        let [w, _] = camera.frame_size;
        let [cx, cy] = camera.centre_px;
        let radii: Vec<f64> =
            layer.cables.iter().map(|(p, _)| (f64::from(p % w) - cx).hypot(f64::from(p / w) - cy)).collect();
        let outside = radii.iter().filter(|r| **r > camera.body_radius_px + 20.0).count();
        assert!(outside > radii.len() / 3, "they reach onto the floor: {outside} of {}", radii.len());
        assert!(radii.iter().all(|r| *r < camera.body_radius_px + 100.0), "a few centimetres, not across the field");
        let again = VenueLayer::build(&camera, &venue, 7);
        assert_eq!(layer.cables, again.cables, "the same seed, the same cables");
        assert!(Venue { cables: 17, ..Venue::default() }.validate().is_err_and(|e| e.contains("venue.cables")));
    }
}
