//! A processed frame as its protocol message (everything but the pictures): what every client
//! is streamed and what a recording keeps on `/omicam/frame`.

use omicam_protocol::pb;

use crate::coords::Pose;
use crate::core::PublishedFrame;
use crate::localise::{Step, TrackStatus, Update};

/// A refusal as the protocol names it.
fn rejection(r: crate::vision::Rejection) -> pb::Rejection {
    use crate::vision::Rejection as R;
    match r {
        R::TooSmall => pb::Rejection::TooSmall,
        R::TooLarge => pb::Rejection::TooLarge,
        R::Elongated => pb::Rejection::Elongated,
        R::NotSolid => pb::Rejection::NotSolid,
        R::OffFloor => pb::Rejection::OffFloor,
        R::FloorBeyond => pb::Rejection::FloorBeyond,
        R::SecondGoal => pb::Rejection::SecondGoal,
        R::OnRobot => pb::Rejection::OnRobot,
    }
}

/// The frame's message without JPEG or masks (each client's stream adds its own); the view's
/// size is the unscaled crop.
pub fn frame_message(frame: &PublishedFrame) -> pb::Frame {
    let n = frame.frame_number;
    let view = &frame.vision.view;
    let crop = frame.vision.crop;
    let fused = frame.localisation.as_ref().and_then(|l| l.pose);
    let passed = frame.vision.detections.iter().map(|d| (d, pb::Rejection::None));
    let refused = frame.vision.rejected.iter().map(|r| (&r.detection, rejection(r.reason)));
    let detections = passed
        .chain(refused)
        .map(|(d, rejection)| {
            let field_xy = fused.map(|p| p.field_from_robot(d.robot_xy_cm));
            pb::Detection {
                class_id: d.class_id,
                visible: rejection == pb::Rejection::None,
                rejection: rejection.into(),
                area_px: d.area_px,
                bbox: Some(pb::Rect { x: d.bbox[0], y: d.bbox[1], width: d.bbox[2], height: d.bbox[3] }),
                centroid_x_px: d.centroid_px[0] as f32,
                centroid_y_px: d.centroid_px[1] as f32,
                bearing_deg: d.bearing_deg as f32,
                distance_cm: d.distance_cm as f32,
                robot_x_cm: d.robot_xy_cm[0] as f32,
                robot_y_cm: d.robot_xy_cm[1] as f32,
                rank: d.rank,
                has_field_position: field_xy.is_some(),
                field_x_cm: field_xy.map_or(0.0, |f| f[0] as f32),
                field_y_cm: field_xy.map_or(0.0, |f| f[1] as f32),
            }
        })
        .collect();
    let mut stages: Vec<pb::StageTiming> = frame
        .vision
        .timings
        .iter()
        .map(|t| pb::StageTiming { stage: t.stage.to_string(), elapsed_us: t.elapsed_us })
        .collect();
    stages.push(pb::StageTiming { stage: "frame_total".into(), elapsed_us: frame.total_us });
    pb::Frame {
        frame_number: n,
        capture_timestamp_us: frame.capture_us,
        jpeg: Default::default(),
        width: view.width,
        height: view.height,
        crop: Some(pb::Rect { x: crop.x, y: crop.y, width: crop.width, height: crop.height }),
        masks: Vec::new(),
        detections,
        stats: Some(pb::Stats {
            fps: frame.fps,
            stages,
            cpu_temp_c: frame.cpu_temp_c.unwrap_or(f32::NAN),
            recording: frame.recording.clone(),
            replay: frame.replay,
            link: frame.link.clone(),
            camera: frame.camera.clone(),
            ..Default::default()
        }),
        sent_timestamp_us: 0,
        source_width: frame.source_size[0],
        source_height: frame.source_size[1],
        mirror_centre_x: frame.mirror[0] as f32,
        mirror_centre_y: frame.mirror[1] as f32,
        mirror_radius_px: frame.mirror[2] as f32,
        localisation: frame.localisation.as_ref().map(localisation_to_pb),
        config_generation: frame.config_generation,
    }
}

fn pose_pb(p: Pose) -> pb::Pose {
    pb::Pose { x_cm: p.x_cm as f32, y_cm: p.y_cm as f32, heading_deg: p.heading_deg as f32 }
}

fn candidate_pb(c: &omicam_core::localise::Candidate) -> pb::Candidate {
    use omicam_core::localise::Refusal;
    let refusal = match c.refusal {
        Refusal::FewOnLines => pb::CandidateRefusal::FewOnLines,
        Refusal::GoalsDisagree => pb::CandidateRefusal::GoalsDisagree,
        Refusal::Outranked => pb::CandidateRefusal::Outranked,
    };
    pb::Candidate {
        pose: Some(pose_pb(c.pose)),
        share_on_lines: c.share_on_lines as f32,
        cost: c.cost as f32,
        refusal: refusal as i32,
    }
}

/// One frame's localisation as its protocol message.
pub fn localisation_to_pb(step: &Step) -> pb::Localisation {
    let status = match step.status {
        TrackStatus::Tracking => pb::LocaliserStatus::Tracking,
        TrackStatus::Lost => pb::LocaliserStatus::Lost,
        TrackStatus::Relocalised => pb::LocaliserStatus::Relocalised,
    };
    let sol = step.fix.solution.as_ref();
    let finite = |v: f64| if v.is_finite() { v as f32 } else { -1.0 };
    pb::Localisation {
        pose: step.pose.map(pose_pb),
        sigma_x_cm: finite(step.sigma[0]),
        sigma_y_cm: finite(step.sigma[1]),
        sigma_heading_deg: finite(step.sigma[2]),
        status: status as i32,
        method: step.fix.method.name().to_string(),
        iterations: sol.map_or(0, |s| s.iterations as u32),
        cost: sol.map_or(0.0, |s| s.cost as f32),
        inliers: sol.map_or(0, |s| s.inliers as u32),
        points: step.fix.points.len() as u32,
        solve_us: step.fix.time_us as u32,
        step_us: step.time_us as u32,
        fix: sol.map(|s| pose_pb(s.pose)),
        path: sol.map_or_else(Vec::new, |s| s.path.iter().map(|p| pose_pb(*p)).collect()),
        cov_xy_cm2: if step.cov_xy_cm2.is_finite() { step.cov_xy_cm2 as f32 } else { 0.0 },
        update: step.update.map_or("", Update::name).to_string(),
        estimate: step.estimate.map(pose_pb),
        goal_pose: step.fix.goal_estimate.map(pose_pb),
        mirror_correction: step.fix.mirror_correction.map(|c| pb::MirrorCorrection {
            scale: c.scale as f32,
            aspect: c.aspect as f32,
            centre_shift_x_px: c.centre_shift_px[0] as f32,
            centre_shift_y_px: c.centre_shift_px[1] as f32,
        }),
        candidates: step.fix.candidates.iter().map(candidate_pb).collect(),
        bound_cm: step.bound_cm as f32,
        line_points_cm: step.fix.points.iter().flat_map(|p| [p.xy_cm[0] as f32, p.xy_cm[1] as f32]).collect(),
        rays: step
            .rays
            .iter()
            .map(|r| pb::RayObservation {
                bearing_deg: r.bearing_deg as f32,
                observed_cm: r.observed_cm as f32,
                expected_cm: r.expected_cm as f32,
                suspicious: r.suspicious,
            })
            .collect(),
        obstacles: step
            .obstacles
            .iter()
            .map(|o| pb::Obstacle {
                bearing_deg: o.bearing_deg as f32,
                distance_cm: o.distance_cm as f32,
                width_cm: o.width_cm as f32,
                robot_x_cm: o.robot_xy_cm[0] as f32,
                robot_y_cm: o.robot_xy_cm[1] as f32,
                field_x_cm: o.field_xy_cm[0] as f32,
                field_y_cm: o.field_xy_cm[1] as f32,
                rays: o.rays as u32,
            })
            .collect(),
        filter: step.filter.name().to_string(),
    }
}
