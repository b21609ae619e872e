//! Candidate checks: is a colour blob the object its class names? A real venue puts the ball's
//! orange on cables and hands and a goal's blue and yellow on other robots, so a blob is kept
//! only if it looks like the object at the distance the mirror model gives (as NUbots checked
//! their ball candidates): a ball is round, a ball's size for its distance and lies on the
//! floor; a goal spans the angle a goal spans at its distance and has no floor behind it.

use super::floor::FloorColour;
use crate::frame::{Mask, RgbImage};

/// Why a candidate is not the object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Rejection {
    /// Smaller than the object looks at its distance.
    TooSmall,
    /// Larger than the object looks at its distance.
    TooLarge,
    /// Long and thin: a cable or a line, not a ball.
    Elongated,
    /// Does not fill its outline as a ball fills its disc: a bent cable, fingers.
    NotSolid,
    /// Not surrounded by floor: on a robot, a hand, or beyond the field's wall.
    OffFloor,
    /// Floor behind it, seen from the robot: a goal stands at the field's end, with only its
    /// wall and the hall behind it.
    FloorBeyond,
    /// Within the robot's own body, around the mirror centre.
    OnRobot,
    /// A larger candidate of the same goal passed: a field has one goal of each colour.
    SecondGoal,
}

impl Rejection {
    /// The reason's name in output and on the wire.
    pub fn name(self) -> &'static str {
        match self {
            Rejection::TooSmall => "too_small",
            Rejection::TooLarge => "too_large",
            Rejection::Elongated => "elongated",
            Rejection::NotSolid => "not_solid",
            Rejection::OffFloor => "off_floor",
            Rejection::FloorBeyond => "floor_beyond",
            Rejection::SecondGoal => "second_goal",
            Rejection::OnRobot => "on_robot",
        }
    }
}

/// What the checks take: the objects' true sizes.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CandidateChecks {
    /// Check ball and goal candidates (rejected ones are reported with their reason, and
    /// nothing downstream takes them).
    pub enabled: bool,
    /// The ball's diameter, cm (RoboCupJunior: 7.4).
    pub ball_diameter_cm: f64,
    /// A goal's width, cm (RoboCupJunior: 60).
    pub goal_width_cm: f64,
}

impl Default for CandidateChecks {
    fn default() -> Self {
        CandidateChecks { enabled: true, ball_diameter_cm: 7.4, goal_width_cm: 60.0 }
    }
}

/// A blob as the checks see it, in crop pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Centroid.
    pub centroid_px: [f64; 2],
    /// Full lengths of the moment ellipse's axes, `[major, minor]`.
    pub axes_px: [f64; 2],
    /// Nearest and farthest mask pixel from the mirror centre (for goals and raised objects;
    /// otherwise the centroid's radius twice).
    pub radial_px: [f64; 2],
    /// Ground distance the mirror model gives it, cm.
    pub distance_cm: f64,
    /// Pixels in it.
    pub area_px: f64,
}

/// The frame around the candidates.
#[derive(Debug, Clone, Copy)]
pub struct Surroundings<'a> {
    /// The cropped view.
    pub view: &'a RgbImage,
    /// The frame's carpet, if one was learnt.
    pub floor: Option<&'a FloorColour>,
    /// The line class's mask (lines count as floor around a ball), if it is at crop size.
    pub lines: Option<&'a Mask>,
    /// Mirror centre, crop pixels.
    pub centre_px: [f64; 2],
    /// Mirror radius: pixels beyond it are not floor.
    pub mirror_radius_px: f64,
    /// The robot's own body: pixels within it say nothing.
    pub robot_radius_px: f64,
}

/// Fewest of its ring's samples around a ball that must be floor or line.
const MIN_FLOOR_AROUND: f64 = 0.55;
/// Fewer pixels than this are too few to tell a ball's shape or surroundings by (a ball at the
/// far end of the field still covers a few hundred at 1280x720).
const MIN_BALL_PIXELS: f64 = 60.0;
/// The floor around a ball is looked at only this near: farther out the mirror squeezes so
/// much floor into a pixel that a ring just outside the ball reaches the wall.
const FLOOR_AROUND_MAX_CM: f64 = 100.0;
/// A goal is rejected when this share of the samples behind it is floor.
const MAX_FLOOR_BEYOND: f64 = 0.6;
/// A ball's long axis may be this much shorter or longer than a ball at its distance (the
/// model is a few percent off, the ball is raised, the JPEG blurs its edge).
const BALL_SIZE_RANGE: [f64; 2] = [0.45, 2.5];
/// A ball is rounder than this (minor over major axis): a ball near the mirror's edge is
/// squashed radially, a cable far more.
const MIN_BALL_ROUNDNESS: f64 = 0.3;
/// A ball fills at least this share of its moment ellipse (a disc fills all of it; the
/// JPEG's ragged edge and a highlight take a little).
const MIN_BALL_FILL: f64 = 0.7;
/// A goal spans at least this share of the angle it spans seen face on at its distance (seen
/// from a corner, or partly hidden by a keeper).
const MIN_GOAL_SPAN: f64 = 0.25;
/// At least this share of the samples just inside a goal's near edge is floor or line: a goal
/// stands on the carpet, where a banner in the hall has the wall below it and a robot's
/// coloured part the robot (a robot in front of the goal may hide some of it).
const MIN_FLOOR_BEFORE_GOAL: f64 = 0.3;

/// Why a ball candidate is not the ball, if it is not.
pub fn check_ball(c: &Candidate, around: &Surroundings, checks: &CandidateChecks) -> Option<Rejection> {
    let [major, minor] = c.axes_px;
    if c.area_px < MIN_BALL_PIXELS {
        return Some(Rejection::TooSmall);
    }
    if major > 6.0 && minor < MIN_BALL_ROUNDNESS * major {
        return Some(Rejection::Elongated);
    }
    // A solid ellipse fills pi/4 of its axes' box; a disc's moment ellipse is the disc.
    if major > 6.0 && c.area_px < MIN_BALL_FILL * std::f64::consts::FRAC_PI_4 * major * minor {
        return Some(Rejection::NotSolid);
    }
    let r = radius(c.centroid_px, around.centre_px);
    if r <= around.robot_radius_px || c.distance_cm <= 0.0 {
        return Some(Rejection::OnRobot);
    }
    if c.distance_cm.is_finite() && c.distance_cm > 0.0 && r > 1.0 {
        // The ball subtends diameter / distance radians around the mirror centre.
        let expected = r * checks.ball_diameter_cm / c.distance_cm;
        if major < BALL_SIZE_RANGE[0] * expected {
            return Some(Rejection::TooSmall);
        }
        if major > BALL_SIZE_RANGE[1] * expected {
            return Some(Rejection::TooLarge);
        }
    }
    if c.distance_cm.is_nan() || c.distance_cm > FLOOR_AROUND_MAX_CM {
        return None;
    }
    let floor = around.floor?;
    // A ring a fifth of the ball's size outside its edge.
    let ring = 0.5 * major + (0.2 * major).max(2.0);
    let points = (0..24).map(|k| {
        let a = std::f64::consts::TAU * f64::from(k) / 24.0;
        [c.centroid_px[0] + ring * a.cos(), c.centroid_px[1] + ring * a.sin()]
    });
    floor_share(around, floor, points, 8).is_some_and(|s| s < MIN_FLOOR_AROUND).then_some(Rejection::OffFloor)
}

/// Why a goal candidate is not a goal, if it is not.
pub fn check_goal(c: &Candidate, around: &Surroundings, checks: &CandidateChecks) -> Option<Rejection> {
    let r = radius(c.centroid_px, around.centre_px);
    if r <= around.robot_radius_px.max(1.0) || c.distance_cm <= 0.0 {
        return Some(Rejection::OnRobot);
    }
    let [dx, dy] = [c.centroid_px[0] - around.centre_px[0], c.centroid_px[1] - around.centre_px[1]];
    let span = c.axes_px[0] / r;
    if c.distance_cm.is_finite() && c.distance_cm > 0.0 {
        let face_on = 2.0 * (0.5 * checks.goal_width_cm / c.distance_cm).atan();
        if span < MIN_GOAL_SPAN * face_on {
            return Some(Rejection::TooSmall);
        }
    }
    let floor = around.floor?;
    let base = dy.atan2(dx);
    let across = |k: i32| base + f64::from(k) * 0.15 * span;
    let at = |a: f64, rr: f64| [around.centre_px[0] + rr * a.cos(), around.centre_px[1] + rr * a.sin()];
    // Five rays across the goal, three samples on each just inside its near edge.
    let before = (-2..=2).flat_map(|k| (1..=3).map(move |step| at(across(k), c.radial_px[0] - 3.0 * f64::from(step))));
    if floor_share(around, floor, before, 5).is_some_and(|s| s < MIN_FLOOR_BEFORE_GOAL) {
        return Some(Rejection::OffFloor);
    }
    // Five rays across the goal, five samples on each just beyond its far edge.
    let points = (-2..=2).flat_map(|k| {
        let a = base + f64::from(k) * 0.15 * span;
        (1..=5).map(move |step| {
            let rr = c.radial_px[1] + 4.0 * f64::from(step);
            [around.centre_px[0] + rr * a.cos(), around.centre_px[1] + rr * a.sin()]
        })
    });
    floor_share(around, floor, points, 5).is_some_and(|s| s > MAX_FLOOR_BEYOND).then_some(Rejection::FloorBeyond)
}

/// The share of `points` that are floor (or line), of those that say anything (not on the
/// robot's body); `None` when fewer than `at_least` do.
fn floor_share(
    around: &Surroundings,
    floor: &FloorColour,
    points: impl Iterator<Item = [f64; 2]>,
    at_least: u32,
) -> Option<f64> {
    let (mut on_floor, mut counted) = (0u32, 0u32);
    for p in points {
        if let Some(is_floor) = is_floor_at(around, floor, p) {
            counted += 1;
            on_floor += u32::from(is_floor);
        }
    }
    (counted >= at_least).then(|| f64::from(on_floor) / f64::from(counted))
}

/// Whether the pixel at `p` is floor or line; `None` on the robot's own body, which says
/// nothing. Beyond the mirror or the view is not floor.
fn is_floor_at(around: &Surroundings, floor: &FloorColour, p: [f64; 2]) -> Option<bool> {
    let r = radius(p, around.centre_px);
    if r <= around.robot_radius_px {
        return None;
    }
    let (w, h) = (around.view.width, around.view.height);
    let (x, y) = (p[0].round(), p[1].round());
    if r >= around.mirror_radius_px || x < 0.0 || y < 0.0 || x >= f64::from(w) || y >= f64::from(h) {
        return Some(false);
    }
    let i = (y as usize) * w as usize + x as usize;
    let rgb = [around.view.data[3 * i], around.view.data[3 * i + 1], around.view.data[3 * i + 2]];
    let line = around.lines.is_some_and(|m| m.data.get(i).is_some_and(|&v| v != 0));
    Some(line || floor.contains(rgb))
}

fn radius(p: [f64; 2], c: [f64; 2]) -> f64 {
    (p[0] - c[0]).hypot(p[1] - c[1])
}

/// Full lengths `[major, minor]` of the ellipse with a blob's central second moments
/// `[mu20, mu11, mu02]` (per pixel).
pub fn ellipse_axes(moments: [f64; 3]) -> [f64; 2] {
    let [a, b, c] = moments;
    let t = ((a - c) * (a - c) + 4.0 * b * b).sqrt();
    let l1 = (0.5 * (a + c + t)).max(0.0);
    let l2 = (0.5 * (a + c - t)).max(0.0);
    [4.0 * l1.sqrt(), 4.0 * l2.sqrt()]
}

#[cfg(test)]
mod tests {
    use super::*;

    const CARPET: [u8; 3] = [52, 110, 98];

    fn view_with(paint: impl Fn(f64, f64) -> Option<[u8; 3]>) -> RgbImage {
        let (w, h) = (401u32, 401u32);
        let mut view = RgbImage::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let px = paint(f64::from(x), f64::from(y)).unwrap_or(CARPET);
                let i = ((y * w + x) * 3) as usize;
                view.data[i..i + 3].copy_from_slice(&px);
            }
        }
        view
    }

    fn around<'a>(view: &'a RgbImage, floor: &'a FloorColour) -> Surroundings<'a> {
        Surroundings {
            view,
            floor: Some(floor),
            lines: None,
            centre_px: [200.0, 200.0],
            mirror_radius_px: 195.0,
            robot_radius_px: 40.0,
        }
    }

    fn floor() -> FloorColour {
        let [_, cb, cr] = crate::vision::floor::luma_chroma(CARPET);
        FloorColour { chroma: [cb, cr], chroma_radius: 8.0, luma: [40.0, 160.0], share: 1.0 }
    }

    #[test]
    fn a_round_ball_of_its_size_on_carpet_is_kept_and_a_cable_a_speck_and_a_ball_on_a_robot_are_not() {
        let f = floor();
        // A ball 100 px from the centre at 30 cm: 7.4 cm subtends 24.7 px.
        let ball = Candidate {
            centroid_px: [200.0, 100.0],
            axes_px: [25.0, 22.0],
            radial_px: [88.0, 112.0],
            distance_cm: 30.0,
            area_px: 432.0,
        };
        let carpet = view_with(|_, _| None);
        assert_eq!(check_ball(&ball, &around(&carpet, &f), &CandidateChecks::default()), None);
        let cable = Candidate { axes_px: [60.0, 6.0], ..ball };
        // A cable bent into an L: an ellipse 30 by 24 px, of which it fills a fifth.
        let bent = Candidate { axes_px: [30.0, 24.0], area_px: 110.0, ..ball };
        assert_eq!(check_ball(&bent, &around(&carpet, &f), &CandidateChecks::default()), Some(Rejection::NotSolid));
        assert_eq!(check_ball(&cable, &around(&carpet, &f), &CandidateChecks::default()), Some(Rejection::Elongated));
        let speck = Candidate { axes_px: [9.0, 8.0], area_px: 61.0, ..ball };
        assert_eq!(check_ball(&speck, &around(&carpet, &f), &CandidateChecks::default()), Some(Rejection::TooSmall));
        let big = Candidate { axes_px: [90.0, 80.0], area_px: 5650.0, ..ball };
        assert_eq!(check_ball(&big, &around(&carpet, &f), &CandidateChecks::default()), Some(Rejection::TooLarge));
        // The same ball on a grey robot body 40 px across.
        let robot = view_with(|x, y| ((x - 200.0).hypot(y - 100.0) < 40.0).then_some([90, 90, 95]));
        assert_eq!(check_ball(&ball, &around(&robot, &f), &CandidateChecks::default()), Some(Rejection::OffFloor));
        // Checks off the size, with a bigger ball in the config: the big one passes.
        let huge = CandidateChecks { ball_diameter_cm: 22.0, ..CandidateChecks::default() };
        assert_eq!(check_ball(&big, &around(&carpet, &f), &huge), None);
    }

    #[test]
    fn a_goal_at_the_wall_is_kept_and_a_marker_tape_or_banner_in_the_hall_is_not() {
        let f = floor();
        // Beyond radius 170 px: the black wall.
        let wall = view_with(|x, y| ((x - 200.0).hypot(y - 200.0) > 170.0).then_some([20, 20, 24]));
        // A goal 150-168 px out, at 100 cm, spanning 0.5 rad (face on 0.58).
        let goal = Candidate {
            centroid_px: [359.0, 200.0],
            axes_px: [80.0, 18.0],
            radial_px: [150.0, 168.0],
            distance_cm: 100.0,
            area_px: 1100.0,
        };
        assert_eq!(check_goal(&goal, &around(&wall, &f), &CandidateChecks::default()), None);
        // A robot's marker: 20 px across at 40 cm, where a goal spans 1.29 rad.
        let marker = Candidate {
            centroid_px: [300.0, 200.0],
            axes_px: [20.0, 10.0],
            radial_px: [95.0, 105.0],
            distance_cm: 40.0,
            area_px: 150.0,
        };
        assert_eq!(check_goal(&marker, &around(&wall, &f), &CandidateChecks::default()), Some(Rejection::TooSmall));
        // Blue tape on the carpet, wide enough, with carpet behind it.
        let tape = Candidate {
            centroid_px: [300.0, 200.0],
            axes_px: [90.0, 10.0],
            radial_px: [95.0, 105.0],
            distance_cm: 40.0,
            area_px: 150.0,
        };
        assert_eq!(check_goal(&tape, &around(&wall, &f), &CandidateChecks::default()), Some(Rejection::FloorBeyond));
        // A banner in the hall, seen beyond the wall's band: the wall below it, no carpet.
        let hall = view_with(|x, y| ((x - 200.0).hypot(y - 200.0) > 140.0).then_some([20, 20, 24]));
        let banner = Candidate { radial_px: [175.0, 190.0], centroid_px: [382.0, 200.0], ..goal };
        assert_eq!(check_goal(&banner, &around(&hall, &f), &CandidateChecks::default()), Some(Rejection::OffFloor));
        // The real goal in front of the same wall stands on the carpet.
        let on_carpet = Candidate { radial_px: [135.0, 150.0], centroid_px: [342.0, 200.0], ..goal };
        assert_eq!(check_goal(&on_carpet, &around(&hall, &f), &CandidateChecks::default()), None);
    }

    #[test]
    fn ellipse_axes_of_a_disc_and_a_bar() {
        // A disc of radius R has mu20 = mu02 = R^2 / 4.
        let [a, b] = ellipse_axes([25.0, 0.0, 25.0]);
        assert!((a - 20.0).abs() < 1e-9 && (b - 20.0).abs() < 1e-9);
        // A bar of length L along x: mu20 = L^2 / 12.
        let [a, b] = ellipse_axes([100.0 / 12.0 * 12.0, 0.0, 0.0]);
        assert!((a - 40.0).abs() < 1e-9 && b == 0.0);
    }
}
