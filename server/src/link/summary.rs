//! What the controller is told per frame, and what it may tell back.

use omicam_protocol::link;

use crate::config::{ClassRole, Config};
use crate::coords::OdometryDelta;
use crate::core::PublishedFrame;
use crate::localise::TrackStatus;

/// Obstacles a summary carries (the nearest first); `robot_link.options` gives nanopb the same.
pub const MAX_OBSTACLES: usize = 4;

/// Largest motion one report may carry, cm (a report every frame at 60 fps moves a few cm; a
/// larger value is line noise that got past the CRC, or a broken controller).
pub const MAX_REPORT_CM: f32 = 200.0;

/// The summary of one frame for the controller.
pub fn vision_summary(frame: &PublishedFrame, config: &Config) -> link::VisionSummary {
    let object = |role: ClassRole| {
        let id = config.class_with_role(role)? as u32;
        frame.vision.detections.iter().find(|d| d.class_id == id && d.rank == 0).map(|d| link::LinkObject {
            seen: true,
            bearing_deg: d.bearing_deg as f32,
            distance_cm: d.distance_cm as f32,
        })
    };
    let step = frame.localisation.as_ref();
    let mut obstacles: Vec<link::LinkObstacle> = step
        .map(|s| {
            s.obstacles
                .iter()
                .map(|o| link::LinkObstacle {
                    bearing_deg: o.bearing_deg as f32,
                    distance_cm: o.distance_cm as f32,
                    width_cm: o.width_cm as f32,
                })
                .collect()
        })
        .unwrap_or_default();
    obstacles.sort_by(|a, b| a.distance_cm.total_cmp(&b.distance_cm));
    obstacles.truncate(MAX_OBSTACLES);
    let status = match step.map(|s| s.status) {
        Some(TrackStatus::Tracking) => link::LinkStatus::Tracking,
        Some(TrackStatus::Relocalised) => link::LinkStatus::Relocalised,
        Some(TrackStatus::Lost) => link::LinkStatus::Lost,
        None => link::LinkStatus::Unspecified,
    };
    let pose = step.and_then(|s| s.pose);
    link::VisionSummary {
        frame: frame.frame_number as u32,
        ball: object(ClassRole::Ball),
        yellow_goal: object(ClassRole::YellowGoal),
        blue_goal: object(ClassRole::BlueGoal),
        pose: pose.map(|p| link::LinkPose {
            x_cm: p.x_cm as f32,
            y_cm: p.y_cm as f32,
            heading_deg: p.heading_deg as f32,
        }),
        sigma_cm: step.filter(|_| pose.is_some()).map_or(0.0, |s| s.sigma[0].max(s.sigma[1]) as f32),
        status: status as i32,
        obstacles,
    }
}

/// Why a controller's report is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReportError {
    /// A value that is not a finite number within range.
    #[error("{field}: expected a finite value within ±{limit}, got {value}")]
    OutOfRange {
        /// The message field.
        field: &'static str,
        /// Its value.
        value: f32,
        /// The limit.
        limit: f32,
    },
}

/// A controller report as the frame loop takes odometry, checked.
pub fn odometry_of(r: &link::ControllerReport) -> Result<(OdometryDelta, Option<f64>), ReportError> {
    let check = |field, value: f32, limit: f32| {
        if value.is_finite() && value.abs() <= limit {
            Ok(f64::from(value))
        } else {
            Err(ReportError::OutOfRange { field, value, limit })
        }
    };
    let delta = OdometryDelta {
        forward_cm: check("forward_cm", r.forward_cm, MAX_REPORT_CM)?,
        left_cm: check("left_cm", r.left_cm, MAX_REPORT_CM)?,
        heading_deg: check("turn_deg", r.turn_deg, 360.0)?,
    };
    let imu = if r.has_imu { Some(check("imu_heading_deg", r.imu_heading_deg, 720.0)?) } else { None };
    Ok((delta, imu))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_largest_summary_fits_a_115200_baud_line_at_60_fps() {
        use prost::Message;
        let o = Some(link::LinkObject { seen: true, bearing_deg: -179.9, distance_cm: 123.4 });
        let largest = link::VisionSummary {
            frame: u32::MAX,
            ball: o,
            yellow_goal: o,
            blue_goal: o,
            pose: Some(link::LinkPose { x_cm: -100.5, y_cm: -80.25, heading_deg: -179.0 }),
            sigma_cm: 0.4,
            status: link::LinkStatus::Relocalised as i32,
            obstacles: vec![
                link::LinkObstacle { bearing_deg: -90.0, distance_cm: 40.0, width_cm: 18.0 };
                MAX_OBSTACLES
            ],
        };
        // What goes on the line is the framed message: it must frame at all (one length byte),
        // and 60 a second must fit the line's rate (8N1: 11,520 bytes a second at 115,200 baud).
        let on_the_line = crate::link::frame(&largest.encode_to_vec()).expect("the largest summary frames").len();
        let per_s = crate::link::serial_bytes_per_s(115_200) as usize;
        assert!(on_the_line * 60 <= per_s, "{on_the_line} bytes a frame, 60 a second, over {per_s} bytes/s");
    }

    #[test]
    fn reports_out_of_range_are_refused_by_field() {
        let ok = link::ControllerReport {
            forward_cm: 3.0,
            left_cm: -1.0,
            turn_deg: 2.0,
            has_imu: true,
            imu_heading_deg: 90.0,
        };
        let (d, imu) = odometry_of(&ok).expect("valid");
        assert_eq!((d.forward_cm, d.left_cm, d.heading_deg, imu), (3.0, -1.0, 2.0, Some(90.0)));
        let bad = link::ControllerReport { left_cm: f32::NAN, ..ok };
        assert!(matches!(odometry_of(&bad), Err(ReportError::OutOfRange { field: "left_cm", .. })));
        let far = link::ControllerReport { forward_cm: 5000.0, ..ok };
        assert!(matches!(odometry_of(&far), Err(ReportError::OutOfRange { field: "forward_cm", .. })));
        // Without the IMU flag its value is ignored.
        let no_imu = link::ControllerReport { has_imu: false, imu_heading_deg: f32::INFINITY, ..ok };
        assert_eq!(odometry_of(&no_imu).expect("valid").1, None);
    }
}
