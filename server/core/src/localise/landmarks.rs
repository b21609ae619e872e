//! A pose from landmarks: image points a user matched to known field points (a line corner, a
//! goal post), dewarped by the mirror model, fitted by the rigid transform that maps them onto
//! the field (least squares, closed form). It is how a team checks a venue set-up by hand and
//! how real frames without ground truth are labelled.

use crate::coords::Pose;

/// One matched pair: where the robot sees a feature and where it is on the field, cm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Landmark {
    /// Robot-relative position, cm (x ahead, y left).
    pub robot_xy_cm: [f64; 2],
    /// Field position, cm.
    pub field_xy_cm: [f64; 2],
}

/// The fitted pose and how well the pairs agree with it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LandmarkFit {
    /// The pose that maps the robot-relative points onto the field points.
    pub pose: Pose,
    /// Per pair, the distance on the field between where the pose puts the seen point and
    /// the true point, cm.
    pub residuals_cm: Vec<f64>,
    /// Root mean square of the residuals, cm.
    pub rms_cm: f64,
    /// The scale that, with a pose of its own, fits the pairs best: how far the mirror
    /// model's distances are off (1 = right, 1.05 = the model puts things 5 % too near).
    pub model_scale: f64,
}

/// Why no pose could be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LandmarkError {
    /// A pose from fewer than three pairs has no residual to check it by.
    #[error("need at least 3 landmark pairs, got {0}")]
    TooFew(usize),
    /// A coordinate is not a finite number.
    #[error("landmark pair {0} has a coordinate that is not a finite number")]
    NotFinite(usize),
    /// All seen points coincide: no heading can be told.
    #[error("the landmarks' image points all dewarp to the same place: no heading can be fitted")]
    Degenerate,
}

/// The least-squares rigid (and, for `model_scale`, similarity) fit of `pairs`.
pub fn pose_from_landmarks(pairs: &[Landmark]) -> Result<LandmarkFit, LandmarkError> {
    if pairs.len() < 3 {
        return Err(LandmarkError::TooFew(pairs.len()));
    }
    if let Some(i) = pairs.iter().position(|l| !l.robot_xy_cm.iter().chain(&l.field_xy_cm).all(|v| v.is_finite())) {
        return Err(LandmarkError::NotFinite(i));
    }
    let n = pairs.len() as f64;
    let mean = |f: &dyn Fn(&Landmark) -> [f64; 2]| {
        let s = pairs.iter().fold([0.0, 0.0], |a, l| [a[0] + f(l)[0], a[1] + f(l)[1]]);
        [s[0] / n, s[1] / n]
    };
    let (pc, qc) = (mean(&|l| l.robot_xy_cm), mean(&|l| l.field_xy_cm));
    // Procrustes in 2D: the rotation's angle from the summed dot and cross products.
    let (mut dot, mut cross, mut spread) = (0.0, 0.0, 0.0);
    for l in pairs {
        let p = [l.robot_xy_cm[0] - pc[0], l.robot_xy_cm[1] - pc[1]];
        let q = [l.field_xy_cm[0] - qc[0], l.field_xy_cm[1] - qc[1]];
        dot += p[0] * q[0] + p[1] * q[1];
        cross += p[0] * q[1] - p[1] * q[0];
        spread += p[0] * p[0] + p[1] * p[1];
    }
    if spread < 1e-9 {
        return Err(LandmarkError::Degenerate);
    }
    let theta = cross.atan2(dot);
    let (s, c) = theta.sin_cos();
    let t = [qc[0] - (c * pc[0] - s * pc[1]), qc[1] - (s * pc[0] + c * pc[1])];
    let pose = Pose { x_cm: t[0], y_cm: t[1], heading_deg: theta.to_degrees() };
    let residuals_cm: Vec<f64> = pairs
        .iter()
        .map(|l| {
            let f = pose.field_from_robot(l.robot_xy_cm);
            (f[0] - l.field_xy_cm[0]).hypot(f[1] - l.field_xy_cm[1])
        })
        .collect();
    let rms_cm = (residuals_cm.iter().map(|r| r * r).sum::<f64>() / n).sqrt();
    let model_scale = dot.hypot(cross) / spread;
    Ok(LandmarkFit { pose, residuals_cm, rms_cm, model_scale })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pose_that_made_the_points_is_found_with_zero_residuals_and_unit_scale() {
        let truth = Pose { x_cm: 41.5, y_cm: -12.25, heading_deg: 97.0 };
        let field = [[96.5, 35.0], [71.5, 20.0], [96.5, -66.0], [50.0, 66.0]];
        let pairs: Vec<Landmark> =
            field.iter().map(|&f| Landmark { robot_xy_cm: truth.robot_from_field(f), field_xy_cm: f }).collect();
        let fit = pose_from_landmarks(&pairs).unwrap();
        assert!((fit.pose.x_cm - truth.x_cm).abs() < 1e-9 && (fit.pose.y_cm - truth.y_cm).abs() < 1e-9);
        assert!(crate::coords::heading_diff_deg(fit.pose.heading_deg, truth.heading_deg).abs() < 1e-9);
        assert!(fit.rms_cm < 1e-9 && (fit.model_scale - 1.0).abs() < 1e-12);
        // A model that puts everything 5 % too near: the scale says so, and the pairs no longer
        // fit a rigid pose exactly.
        let near: Vec<Landmark> =
            pairs.iter().map(|l| Landmark { robot_xy_cm: l.robot_xy_cm.map(|v| v / 1.05), ..*l }).collect();
        let fit = pose_from_landmarks(&near).unwrap();
        assert!((fit.model_scale - 1.05).abs() < 1e-9, "{}", fit.model_scale);
        assert!(fit.rms_cm > 0.5, "{}", fit.rms_cm);
    }

    #[test]
    fn too_few_pairs_bad_numbers_and_one_point_are_refused() {
        let l = Landmark { robot_xy_cm: [10.0, 0.0], field_xy_cm: [0.0, 0.0] };
        assert_eq!(pose_from_landmarks(&[l, l]), Err(LandmarkError::TooFew(2)));
        let bad = Landmark { robot_xy_cm: [f64::NAN, 0.0], ..l };
        assert_eq!(pose_from_landmarks(&[l, bad, l]), Err(LandmarkError::NotFinite(1)));
        assert_eq!(pose_from_landmarks(&[l, l, l]), Err(LandmarkError::Degenerate));
    }
}
