//! Live tuning: the robot's config session, undo history and colour sampling (no UI here).

pub mod history;
pub mod sampling;
pub mod session;

pub use session::{EditDelay, Notice, Session};

/// Problems as `field: reason` items joined by `sep`, for one label.
pub fn problems_text(problems: &[omicam::config::FieldProblem], sep: &str) -> String {
    problems.iter().map(|p| format!("{}: {}", p.field, p.reason)).collect::<Vec<_>>().join(sep)
}
