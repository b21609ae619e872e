//! Fusing odometry with the solver's fixes: an extended Kalman filter over (x, y, heading), a
//! moving average carried along by odometry, or no filter (the last fix, dead-reckoned).
//!
//! The Kalman gate follows Tech United's three conditions: a fix is used only when it is
//! trusted (the caller says so), when it agrees with the prediction (Mahalanobis distance under
//! the gate), and a run of fixes that agree with each other but not with the filter for
//! `persistence` frames resets it, so a kidnapped robot does not believe its odometry forever.

use std::collections::VecDeque;

use crate::coords::{OdometryDelta, Pose, heading_diff_deg};

/// Which fusion runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FilterKind {
    /// Extended Kalman filter: odometry predicts, fixes correct, weighted by their uncertainty.
    #[default]
    Kalman,
    /// Mean of the last `average_window` fixes, each moved along by the odometry since.
    Average,
    /// The latest fix as is, dead-reckoned between fixes.
    None,
}

impl FilterKind {
    /// Name used in output.
    pub fn name(self) -> &'static str {
        match self {
            FilterKind::Kalman => "kalman",
            FilterKind::Average => "average",
            FilterKind::None => "none",
        }
    }
}

/// Noise model and gate of the filter.
#[derive(Debug, Clone, PartialEq)]
pub struct FilterConfig {
    /// Which fusion runs.
    pub kind: FilterKind,
    /// Odometry translation noise, standard deviation as a share of the distance moved.
    pub odometry_noise: f64,
    /// Odometry heading noise per frame, degrees, plus 5 % of the turn.
    pub heading_noise_deg: f64,
    /// Smallest standard deviation of a fix, cm (its normal-matrix sigma ignores model bias).
    pub fix_floor_cm: f64,
    /// Smallest standard deviation of a fix's heading, degrees.
    pub fix_floor_deg: f64,
    /// Mahalanobis distance squared beyond which a fix disagrees (16.3 = chi-square 3 dof, 99.9 %).
    pub gate: f64,
    /// Disagreeing fixes that agree with each other this many frames in a row reset the filter.
    pub persistence: u32,
    /// Fixes averaged by [`FilterKind::Average`].
    pub average_window: usize,
}

impl Default for FilterConfig {
    fn default() -> Self {
        FilterConfig {
            kind: FilterKind::Kalman,
            odometry_noise: 0.1,
            heading_noise_deg: 0.3,
            fix_floor_cm: 0.7,
            fix_floor_deg: 0.4,
            gate: 16.3,
            persistence: 4,
            average_window: 8,
        }
    }
}

/// What the filter did with a fix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Update {
    /// The fix was fused.
    Accepted,
    /// The fix disagreed with the prediction and was ignored.
    Rejected,
    /// The filter restarted from the fix (first fix, persistent disagreement, or forced).
    Reset,
}

impl Update {
    /// Name used in output.
    pub fn name(self) -> &'static str {
        match self {
            Update::Accepted => "accepted",
            Update::Rejected => "rejected",
            Update::Reset => "reset",
        }
    }
}

type Mat3 = [[f64; 3]; 3];

/// The fused pose over time.
#[derive(Debug, Clone)]
pub struct PoseFilter {
    cfg: FilterConfig,
    /// Mean as (x cm, y cm, heading rad).
    mean: Option<[f64; 3]>,
    cov: Mat3,
    /// Consecutive disagreeing fixes, each carried along by odometry, for the persistence rule.
    disagreeing: Vec<Pose>,
    /// Recent fixes for the moving average, carried along by odometry.
    window: VecDeque<Pose>,
}

impl PoseFilter {
    /// An empty filter (no pose until the first fix or [`PoseFilter::reset`]).
    pub fn new(cfg: FilterConfig) -> Self {
        PoseFilter { cfg, mean: None, cov: [[0.0; 3]; 3], disagreeing: Vec::new(), window: VecDeque::new() }
    }

    /// The settings.
    pub fn config(&self) -> &FilterConfig {
        &self.cfg
    }

    /// The fused pose, if there is one.
    pub fn pose(&self) -> Option<Pose> {
        self.mean.map(|[x, y, h]| Pose { x_cm: x, y_cm: y, heading_deg: h.to_degrees() })
    }

    /// Standard deviations of x, y (cm) and heading (deg).
    pub fn sigma(&self) -> [f64; 3] {
        let c = &self.cov;
        [c[0][0].max(0.0).sqrt(), c[1][1].max(0.0).sqrt(), c[2][2].max(0.0).sqrt().to_degrees()]
    }

    /// Covariance of x and y, cm²: with the two sigmas it gives the uncertainty ellipse.
    pub fn cov_xy(&self) -> f64 {
        self.cov[0][1]
    }

    /// Forgets everything (no pose).
    pub fn clear(&mut self) {
        self.mean = None;
        self.disagreeing.clear();
        self.window.clear();
    }

    /// Restarts from `pose` with standard deviations `sigma` (cm, cm, deg).
    pub fn reset(&mut self, pose: Pose, sigma: [f64; 3]) {
        let (sx, sy, sh) = (sigma[0].max(self.cfg.fix_floor_cm), sigma[1].max(self.cfg.fix_floor_cm), sigma[2]);
        let sh = sh.max(self.cfg.fix_floor_deg).to_radians();
        self.mean = Some([pose.x_cm, pose.y_cm, pose.heading_deg.to_radians()]);
        self.cov = [[sx * sx, 0.0, 0.0], [0.0, sy * sy, 0.0], [0.0, 0.0, sh * sh]];
        self.disagreeing.clear();
        self.window.clear();
        self.window.push_back(pose);
    }

    /// Moves the pose by one frame's odometry and grows its uncertainty accordingly.
    pub fn predict(&mut self, odo: &OdometryDelta) {
        let Some(m) = self.mean else { return };
        let h = m[2];
        let (s, c) = h.sin_cos();
        let (f, l) = (odo.forward_cm, odo.left_cm);
        let moved = odo.apply(self.pose().unwrap_or_default());
        self.mean = Some([moved.x_cm, moved.y_cm, moved.heading_deg.to_radians()]);
        // Jacobian of the motion with respect to the state.
        let fj: Mat3 = [[1.0, 0.0, -s * f - c * l], [0.0, 1.0, c * f - s * l], [0.0, 0.0, 1.0]];
        let st = self.cfg.odometry_noise * f.hypot(l);
        let sh = (self.cfg.heading_noise_deg + 0.05 * odo.heading_deg.abs()).to_radians();
        let mut p = mul(&mul(&fj, &self.cov), &transpose(&fj));
        p[0][0] += st * st;
        p[1][1] += st * st;
        p[2][2] += sh * sh;
        self.cov = p;
        for q in self.disagreeing.iter_mut().chain(self.window.iter_mut()) {
            *q = odo.apply(*q);
        }
    }

    /// Offers a trusted fix with its standard deviations (cm, cm, deg); returns what was done.
    pub fn update(&mut self, fix: Pose, sigma: [f64; 3]) -> Update {
        let Some(m) = self.mean else {
            self.reset(fix, sigma);
            return Update::Reset;
        };
        let fl = self.cfg.fix_floor_cm;
        let r = [sigma[0].max(fl), sigma[1].max(fl), sigma[2].max(self.cfg.fix_floor_deg).to_radians()];
        let innovation =
            [fix.x_cm - m[0], fix.y_cm - m[1], heading_diff_deg(fix.heading_deg, m[2].to_degrees()).to_radians()];
        let mut s = self.cov;
        for (k, rk) in r.iter().enumerate() {
            s[k][k] += rk * rk;
        }
        let Some(s_inv) = invert(&s) else {
            self.reset(fix, sigma);
            return Update::Reset;
        };
        let d2: f64 = (0..3).map(|i| (0..3).map(|j| innovation[i] * s_inv[i][j] * innovation[j]).sum::<f64>()).sum();
        if d2 > self.cfg.gate {
            let agrees_with_run = self.disagreeing.last().is_none_or(|q| {
                (q.x_cm - fix.x_cm).hypot(q.y_cm - fix.y_cm) < 5.0 * fl.max(1.0)
                    && heading_diff_deg(q.heading_deg, fix.heading_deg).abs() < 10.0
            });
            if !agrees_with_run {
                self.disagreeing.clear();
            }
            self.disagreeing.push(fix);
            if self.disagreeing.len() as u32 >= self.cfg.persistence {
                self.reset(fix, sigma);
                return Update::Reset;
            }
            return Update::Rejected;
        }
        self.disagreeing.clear();
        match self.cfg.kind {
            FilterKind::Kalman => {
                let k = mul(&self.cov, &s_inv);
                let mut next = m;
                for (i, n) in next.iter_mut().enumerate() {
                    *n += (0..3).map(|j| k[i][j] * innovation[j]).sum::<f64>();
                }
                let mut ik = [[0.0; 3]; 3];
                for i in 0..3 {
                    for j in 0..3 {
                        ik[i][j] = f64::from(u8::from(i == j)) - k[i][j];
                    }
                }
                self.cov = mul(&ik, &self.cov);
                self.mean = Some(next);
            }
            FilterKind::Average => {
                self.window.push_back(fix);
                while self.window.len() > self.cfg.average_window.max(1) {
                    self.window.pop_front();
                }
                let n = self.window.len() as f64;
                let (mut x, mut y, mut hs, mut hc) = (0.0, 0.0, 0.0, 0.0);
                for q in &self.window {
                    x += q.x_cm / n;
                    y += q.y_cm / n;
                    let (s, c) = q.heading_deg.to_radians().sin_cos();
                    hs += s;
                    hc += c;
                }
                self.mean = Some([x, y, hs.atan2(hc)]);
                self.cov = [[r[0] * r[0] / n, 0.0, 0.0], [0.0, r[1] * r[1] / n, 0.0], [0.0, 0.0, r[2] * r[2] / n]];
            }
            FilterKind::None => {
                self.mean = Some([fix.x_cm, fix.y_cm, fix.heading_deg.to_radians()]);
                self.cov = [[r[0] * r[0], 0.0, 0.0], [0.0, r[1] * r[1], 0.0], [0.0, 0.0, r[2] * r[2]]];
            }
        }
        Update::Accepted
    }
}

fn mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut out = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            out[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

fn transpose(a: &Mat3) -> Mat3 {
    let mut out = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            out[i][j] = a[j][i];
        }
    }
    out
}

fn invert(m: &Mat3) -> Option<Mat3> {
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    if !det.is_finite() || det.abs() < 1e-300 {
        return None;
    }
    let mut inv = [[0.0; 3]; 3];
    for (i, row) in inv.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            // Cofactor of (j, i): the adjugate is the transposed cofactor matrix.
            let (a, b) = ((j + 1) % 3, (j + 2) % 3);
            let (c, d) = ((i + 1) % 3, (i + 2) % 3);
            *v = (m[a][c] * m[b][d] - m[a][d] * m[b][c]) / det;
        }
    }
    Some(inv)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(x: f64, y: f64, h: f64) -> Pose {
        Pose { x_cm: x, y_cm: y, heading_deg: h }
    }

    #[test]
    fn inverse_is_an_inverse() {
        let m = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let p = mul(&m, &invert(&m).unwrap());
        for (i, row) in p.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert!((v - f64::from(u8::from(i == j))).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn kalman_weighs_prediction_and_fix_by_their_uncertainty() {
        let mut f = PoseFilter::new(FilterConfig::default());
        assert_eq!(f.update(pose(0.0, 0.0, 0.0), [1.0, 1.0, 0.5]), Update::Reset);
        // Equal uncertainty on both sides: the fused pose lands halfway.
        assert_eq!(f.update(pose(2.0, 0.0, 0.0), [1.0, 1.0, 0.5]), Update::Accepted);
        let p = f.pose().unwrap();
        assert!((p.x_cm - 1.0).abs() < 1e-9, "{p:?}");
        assert!(f.sigma()[0] < 1.0, "fusing shrinks the uncertainty");
        // Odometry moves the pose in the robot's frame and grows the uncertainty.
        let before = f.sigma()[0];
        f.predict(&OdometryDelta { forward_cm: 0.0, left_cm: 10.0, heading_deg: 90.0 });
        let p = f.pose().unwrap();
        assert!((p.x_cm - 1.0).abs() < 1e-9 && (p.y_cm - 10.0).abs() < 1e-9 && (p.heading_deg - 90.0).abs() < 1e-9);
        assert!(f.sigma()[1] > before);
    }

    #[test]
    fn an_outlier_is_rejected_and_a_persistent_one_resets() {
        let mut f = PoseFilter::new(FilterConfig { persistence: 3, ..FilterConfig::default() });
        f.update(pose(0.0, 0.0, 0.0), [0.5, 0.5, 0.2]);
        assert_eq!(f.update(pose(100.0, 0.0, 0.0), [0.5, 0.5, 0.2]), Update::Rejected);
        assert!(f.pose().unwrap().x_cm.abs() < 1e-9, "a rejected fix leaves the pose alone");
        // An outlier elsewhere breaks the run; then three agreeing ones (with odometry) reset.
        assert_eq!(f.update(pose(-80.0, 50.0, 0.0), [0.5, 0.5, 0.2]), Update::Rejected);
        assert_eq!(f.update(pose(100.0, 0.0, 0.0), [0.5, 0.5, 0.2]), Update::Rejected);
        f.predict(&OdometryDelta { forward_cm: 2.0, left_cm: 0.0, heading_deg: 0.0 });
        assert_eq!(f.update(pose(102.0, 0.0, 0.0), [0.5, 0.5, 0.2]), Update::Rejected);
        assert_eq!(f.update(pose(102.2, 0.1, 0.0), [0.5, 0.5, 0.2]), Update::Reset);
        assert!((f.pose().unwrap().x_cm - 102.2).abs() < 1e-9);
    }

    #[test]
    fn average_carries_old_fixes_along_with_odometry() {
        let cfg = FilterConfig { kind: FilterKind::Average, average_window: 4, ..FilterConfig::default() };
        let mut f = PoseFilter::new(cfg);
        f.update(pose(0.0, 0.0, 0.0), [1.0, 1.0, 0.5]);
        for k in 1..=6 {
            f.predict(&OdometryDelta { forward_cm: 1.0, left_cm: 0.0, heading_deg: 0.0 });
            // Fixes alternate 0.5 cm either side of the true track at x = k.
            let e = if k % 2 == 0 { 0.5 } else { -0.5 };
            assert_eq!(f.update(pose(f64::from(k) + e, 0.0, 0.0), [1.0, 1.0, 0.5]), Update::Accepted);
        }
        // No lag: a plain average of the last four fixes would trail the robot by 1.5 cm.
        let p = f.pose().unwrap();
        assert!((p.x_cm - 6.0).abs() < 0.2, "{p:?}");
    }
}
