//! Live tuning: the robot's config session, undo history and colour sampling (no UI here).

pub mod history;
pub mod sampling;
pub mod session;

pub use session::{EditDelay, Notice, Session};
