//! `GetCostmap` and `GetField`: the localiser's cost around a held frame's pose, and the field it
//! runs on, for the app's field view and `omicam costmap`.

use std::time::{Duration, Instant};

use omicam_protocol::pb::{self, envelope::Body};

use super::handlers::{error_body, internal, invalid, problem};
use crate::coords::Pose;
use crate::core::CoreHandle;
use crate::localise::CostMapError;

/// Default half-width of the window, cm.
pub const DEFAULT_WINDOW_CM: f32 = 50.0;
/// Default cell spacing, cm.
pub const DEFAULT_STEP_CM: f32 = 1.0;

/// Computes a cost map off the runtime, one at a time across all clients; those without the
/// token within their shared [`crate::net::ComputeBudget`].
pub async fn costmap(core: &CoreHandle, g: pb::GetCostmap, with_token: bool) -> Body {
    let held = if g.frame_number == 0 {
        core.frames.borrow().as_ref().and_then(|f| {
            let step = f.localisation.clone()?;
            Some((f.frame_number, std::sync::Arc::new(step), f.model.clone()))
        })
    } else {
        core.evidence.get(g.frame_number).map(|e| (e.frame_number, e.step, e.model))
    };
    let Some((frame_number, step, model)) = held else {
        if g.frame_number == 0 {
            return error_body(
                pb::ErrorCode::BadRequest,
                "no localised frame yet (localisation.enabled = false, or no frame processed)".into(),
            );
        }
        let span = core.evidence.span().map_or("none".to_string(), |(a, b)| format!("{a} to {b}"));
        return invalid(
            "GetCostmap refused",
            vec![problem("frame_number", format!("frame {} is not held (the last 10 s: {span})", g.frame_number))],
        );
    };
    let Some(model) = model else {
        return error_body(
            pb::ErrorCode::BadRequest,
            "the localiser is off (localisation.enabled = false or no field): no cost to map".into(),
        );
    };
    let around = step.pose.or_else(|| step.fix.solution.as_ref().map(|s| s.pose));
    let centre = match (&g.centre, around) {
        (Some(c), _) => {
            Pose { x_cm: f64::from(c.x_cm), y_cm: f64::from(c.y_cm), heading_deg: f64::from(c.heading_deg) }
        }
        (None, Some(p)) => p,
        (None, None) => {
            return invalid(
                "GetCostmap refused",
                vec![problem("centre", format!("frame {frame_number} has no pose: give a centre"))],
            );
        }
    };
    let heading = g.heading_deg.map_or(centre.heading_deg, f64::from);
    let window = if g.window_cm == 0.0 { DEFAULT_WINDOW_CM } else { g.window_cm };
    let step_cm = if g.step_cm == 0.0 { DEFAULT_STEP_CM } else { g.step_cm };
    if !with_token && let Err(wait) = core.watcher_compute.admit() {
        let share = crate::net::WATCHER_CORE_SHARE * 100.0;
        return error_body(
            pb::ErrorCode::BadRequest,
            format!(
                "cost maps for clients without the token take at most {share:.0} % of a core in all, so the \
                 robot's vision keeps its cores: try again in {:.1} s, or connect with the token",
                wait.as_secs_f64()
            ),
        );
    }
    let Ok(Ok(_permit)) = tokio::time::timeout(Duration::from_secs(2), core.costmaps.acquire()).await else {
        return error_body(pb::ErrorCode::BadRequest, "another cost map is being computed: try again".into());
    };
    let points = step.fix.points.clone();
    let job = move || {
        let t = Instant::now();
        let grid = model.grid(&points, [centre.x_cm, centre.y_cm], heading, f64::from(window), f64::from(step_cm));
        (grid, t.elapsed(), points.len())
    };
    let Ok((grid, took, points)) = tokio::task::spawn_blocking(job).await else {
        return internal("the cost map did not finish (the server is shutting down)");
    };
    if !with_token {
        core.watcher_compute.spend(took);
    }
    match grid {
        Ok(g) => Body::Costmap(pb::Costmap {
            frame_number,
            window_cm: g.half_window_cm as f32,
            step_cm: g.step_cm as f32,
            heading_deg: g.heading_deg as f32,
            centre_x_cm: g.centre[0] as f32,
            centre_y_cm: g.centre[1] as f32,
            side: g.side as u32,
            costs: g.costs,
            min_x_cm: g.min_xy_cm[0] as f32,
            min_y_cm: g.min_xy_cm[1] as f32,
            min_cost: g.min_cost as f32,
            time_us: took.as_micros() as u32,
            points: points as u32,
        }),
        Err(CostMapError::Invalid { field, reason }) => invalid("GetCostmap refused", vec![problem(field, reason)]),
        Err(e @ CostMapError::NoPoints) => error_body(pb::ErrorCode::BadRequest, format!("frame {frame_number}: {e}")),
    }
}

/// The field of the newest frame's localiser.
pub fn field(core: &CoreHandle) -> Body {
    let frame = core.frames.borrow().clone();
    match frame.as_ref().and_then(|f| f.model.as_ref()) {
        Some(m) => Body::FieldReply(pb::FieldReply { toml: m.field.to_toml(), name: m.field.name.clone() }),
        None if frame.is_none() => error_body(pb::ErrorCode::BadRequest, "no frame has been processed yet".into()),
        None => error_body(
            pb::ErrorCode::BadRequest,
            "the localiser is off (localisation.enabled = false or no field): no field in use".into(),
        ),
    }
}
