//! The pose the goals alone imply: a first guess for the global search, far cheaper than the
//! grid. The 2020 system triangulated its position from both goals' bearings (with a sign
//! slip in its blue goal's vector); here both goals give the heading too, and one goal with the
//! IMU's heading gives the position.

use super::GoalSighting;
use crate::coords::{self, Pose};
use crate::field::FieldModel;

/// Directions closer than this to parallel (or opposite) make bearing triangulation unstable;
/// the goals' distances are used instead.
const MIN_TRIANGULATION_SIN: f64 = 0.35;

/// The pose implied by the seen goals: with both goals, heading and position from their
/// bearings and distances (or, given the heading, the bearings' intersection); with one goal,
/// only when `heading_deg` is known. `None` when the goals do not determine a pose.
pub fn goal_estimate(field: &FieldModel, goals: &[GoalSighting], heading_deg: Option<f64>) -> Option<Pose> {
    let seen: Vec<([f64; 2], &GoalSighting)> = goals
        .iter()
        .filter(|g| g.bearing_deg.is_finite() && g.distance_cm.is_finite() && g.distance_cm > 0.0)
        .filter_map(|g| Some((field.goal(g.colour)?.mouth_centre(), g)))
        .collect();
    let rel = |g: &GoalSighting| {
        let (s, c) = g.bearing_deg.to_radians().sin_cos();
        [g.distance_cm * c, g.distance_cm * s]
    };
    let heading = match (heading_deg, seen.as_slice()) {
        (Some(h), _) if !seen.is_empty() => h,
        (None, [(a, ga), (b, gb), ..]) if a != b => {
            // The robot-frame vector between the goals, against the same vector on the field.
            let (ra, rb) = (rel(ga), rel(gb));
            let seen_deg = coords::bearing_deg(rb[0] - ra[0], rb[1] - ra[1]);
            let field_deg = (b[1] - a[1]).atan2(b[0] - a[0]).to_degrees();
            field_deg - seen_deg
        }
        _ => return None,
    };
    let from = |pose_heading: f64, g: &[f64; 2], s: &GoalSighting| {
        let p = Pose { x_cm: 0.0, y_cm: 0.0, heading_deg: pose_heading }.field_from_robot(rel(s));
        [g[0] - p[0], g[1] - p[1]]
    };
    let xy = match seen.as_slice() {
        [(a, ga), (b, gb), ..] if heading_deg.is_some() => {
            triangulate(*a, ga.bearing_deg + heading, *b, gb.bearing_deg + heading).unwrap_or_else(|| {
                let (pa, pb) = (from(heading, a, ga), from(heading, b, gb));
                [(pa[0] + pb[0]) / 2.0, (pa[1] + pb[1]) / 2.0]
            })
        }
        [(a, ga), (b, gb), ..] => {
            let (pa, pb) = (from(heading, a, ga), from(heading, b, gb));
            [(pa[0] + pb[0]) / 2.0, (pa[1] + pb[1]) / 2.0]
        }
        [(a, ga)] => from(heading, a, ga),
        [] => return None,
    };
    let heading_deg = (heading + 180.0).rem_euclid(360.0) - 180.0;
    (xy[0].is_finite() && xy[1].is_finite()).then_some(Pose { x_cm: xy[0], y_cm: xy[1], heading_deg })
}

/// The point from which `a` is seen along field angle `deg_a` and `b` along `deg_b`, when the
/// two directions are far enough from parallel and both goals lie ahead along them.
fn triangulate(a: [f64; 2], deg_a: f64, b: [f64; 2], deg_b: f64) -> Option<[f64; 2]> {
    let (sa, ca) = deg_a.to_radians().sin_cos();
    let (sb, cb) = deg_b.to_radians().sin_cos();
    // p + ta ua = a and p + tb ub = b: ta ua - tb ub = a - b.
    let det = ca * -sb - (-cb) * sa;
    if det.abs() < MIN_TRIANGULATION_SIN {
        return None;
    }
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    let ta = (dx * -sb - (-cb) * dy) / det;
    let tb = (ca * dy - sa * dx) / det;
    (ta > 0.0 && tb > 0.0).then_some([a[0] - ta * ca, a[1] - ta * sa])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::GoalColour;

    fn sightings(field: &FieldModel, truth: Pose) -> Vec<GoalSighting> {
        field
            .goals
            .iter()
            .map(|g| {
                let r = truth.robot_from_field(g.mouth_centre());
                GoalSighting {
                    colour: g.colour,
                    bearing_deg: coords::bearing_deg(r[0], r[1]),
                    distance_cm: r[0].hypot(r[1]),
                }
            })
            .collect()
    }

    #[test]
    fn both_goals_give_the_pose_with_or_without_the_heading() {
        let field = FieldModel::preset("international").expect("preset");
        for truth in [
            Pose { x_cm: 30.0, y_cm: -20.0, heading_deg: 40.0 },
            Pose { x_cm: -70.0, y_cm: 50.0, heading_deg: -135.0 },
            Pose { x_cm: 10.0, y_cm: 0.0, heading_deg: 90.0 },
        ] {
            let seen = sightings(&field, truth);
            for heading in [None, Some(truth.heading_deg)] {
                let p = goal_estimate(&field, &seen, heading).expect("a pose");
                assert!((p.x_cm - truth.x_cm).hypot(p.y_cm - truth.y_cm) < 1e-6, "{p:?} vs {truth:?}");
                assert!(coords::heading_diff_deg(p.heading_deg, truth.heading_deg).abs() < 1e-6, "{p:?}");
            }
        }
    }

    #[test]
    fn one_goal_needs_the_heading_and_none_gives_nothing() {
        let field = FieldModel::preset("international").expect("preset");
        let truth = Pose { x_cm: -40.0, y_cm: 25.0, heading_deg: 10.0 };
        let yellow: Vec<GoalSighting> =
            sightings(&field, truth).into_iter().filter(|g| g.colour == GoalColour::Yellow).collect();
        assert_eq!(goal_estimate(&field, &yellow, None), None);
        let p = goal_estimate(&field, &yellow, Some(10.0)).expect("a pose");
        assert!((p.x_cm - truth.x_cm).hypot(p.y_cm - truth.y_cm) < 1e-6, "{p:?}");
        assert_eq!(goal_estimate(&field, &[], Some(10.0)), None);
    }

    #[test]
    fn with_the_heading_bearings_alone_place_the_robot_off_the_goals_axis() {
        // Distances 30 % too long (a goal's raised walls): triangulation does not use them.
        let field = FieldModel::preset("international").expect("preset");
        let truth = Pose { x_cm: 20.0, y_cm: 60.0, heading_deg: -30.0 };
        let seen: Vec<GoalSighting> = sightings(&field, truth)
            .into_iter()
            .map(|g| GoalSighting { distance_cm: g.distance_cm * 1.3, ..g })
            .collect();
        let p = goal_estimate(&field, &seen, Some(truth.heading_deg)).expect("a pose");
        assert!((p.x_cm - truth.x_cm).hypot(p.y_cm - truth.y_cm) < 1e-6, "{p:?}");
    }
}
