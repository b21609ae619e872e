//! Mirror calibration (issue 7): from tape marks or field lines to a [`DewarpModel`].
//!
//! [`points`] reads and writes the 2020 calibration CSV; [`fit`] fits a model family to
//! (pixel radius, cm) points; [`report`] scores a fit and picks one for `auto`; [`marks`] finds
//! tape strips along a ray of an image; [`auto`] fits the model and the mirror centre to the
//! field lines seen from a known pose; [`snippet`] writes a model as config TOML.
//!
//! [`DewarpModel`]: crate::vision::DewarpModel

pub mod auto;
pub mod circle;
pub mod fit;
mod linalg;
pub mod marks;
pub mod points;
pub mod report;
pub mod snippet;

pub use fit::{ALL_KINDS, FitError, MODEL_NAMES, ModelChoice, ModelKind, fit};
pub use points::{CalPoint, PointsError};
pub use report::{AutoChoice, FitReport, choose_auto, report, report_all};
