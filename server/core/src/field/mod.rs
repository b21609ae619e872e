//! Field models: geometry presets, the 2020 `.ff` grid format and the distance map the
//! localiser matches line points against.

mod distance_map;
mod ff;
mod model;

pub use distance_map::{DistanceMap, DistanceSample};
pub use ff::{FieldFileError, FieldFileMessage, FieldGrid, GridComparison};
pub use model::{FieldColours, FieldError, FieldModel, Goal, GoalColour, LineShape, Primitive, Rgb, Walls};

/// Names of the built-in field presets (files in `assets/fields/`).
pub const PRESET_NAMES: &[&str] = &["international", "australian", "superteam", "msl"];

/// The TOML text of a built-in preset.
pub fn preset_toml(name: &str) -> Option<&'static str> {
    Some(match name {
        "international" => include_str!("../../../../assets/fields/international.toml"),
        "australian" => include_str!("../../../../assets/fields/australian.toml"),
        "superteam" => include_str!("../../../../assets/fields/superteam.toml"),
        "msl" => include_str!("../../../../assets/fields/msl.toml"),
        _ => return None,
    })
}

impl FieldModel {
    /// A built-in preset by name.
    pub fn preset(name: &str) -> Result<Self, FieldError> {
        let text = preset_toml(name).ok_or_else(|| FieldError::UnknownPreset(name.to_string()))?;
        Self::from_toml(text, &format!("preset {name}"))
    }

    /// A preset name, or else a path to a field TOML file.
    pub fn preset_or_file(name_or_path: &str) -> Result<Self, FieldError> {
        if preset_toml(name_or_path).is_some() {
            Self::preset(name_or_path)
        } else if name_or_path.ends_with(".toml") || std::path::Path::new(name_or_path).exists() {
            Self::load(std::path::Path::new(name_or_path))
        } else {
            Err(FieldError::UnknownPreset(name_or_path.to_string()))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_parses_and_has_both_goals() {
        for name in PRESET_NAMES {
            let f = FieldModel::preset(name).unwrap();
            assert_eq!(&f.name, name);
            assert!(f.goal(GoalColour::Blue).unwrap().mouth_x_cm > 0.0, "{name}: blue goal at +x");
            assert!(f.goal(GoalColour::Yellow).unwrap().mouth_x_cm < 0.0, "{name}: yellow goal at -x");
        }
    }

    #[test]
    fn international_geometry_matches_the_rules() {
        let f = FieldModel::preset("international").unwrap();
        assert_eq!(f.board_cm, [243.0, 182.0]);
        // On the outer line, the penalty box's far side and its rounded corner.
        assert!(f.is_line([96.5, 50.0]) && f.is_line([0.0, -66.0]));
        assert!(f.is_line([-71.5, 0.0]) && f.is_line([71.5, 19.0]));
        let corner = [-86.5 + 15.0 * 45f64.to_radians().cos(), 20.0 + 15.0 * 45f64.to_radians().sin()];
        assert!(f.nearest_line(corner).0 < 1e-9);
        // The square corner the arc replaces is off paint.
        assert!(!f.is_line([-71.5, 35.0]));
        assert!(!f.is_line([0.0, 0.0]));
    }

    #[test]
    fn bad_fields_name_the_key() {
        let text = preset_toml("international").unwrap().replace("line_width_cm = 2.0", "line_width_cm = -1.0");
        let err = FieldModel::from_toml(&text, "x.toml").unwrap_err().to_string();
        assert!(err.contains("x.toml") && err.contains("line_width_cm"), "{err}");
        let text = preset_toml("international").unwrap().replace("board_cm", "bored_cm");
        let err = FieldModel::from_toml(&text, "y.toml").unwrap_err().to_string();
        assert!(err.contains("y.toml") && err.contains("bored_cm"), "{err}");
        let text = preset_toml("international").unwrap().replace("max = [96.5, 66.0]", "max = [196.5, 66.0]");
        let err = FieldModel::from_toml(&text, "z.toml").unwrap_err().to_string();
        assert!(err.contains("outside the board"), "{err}");
        assert!(FieldModel::preset("wembley").unwrap_err().to_string().contains("international"));
    }

    #[test]
    fn sizes_that_would_exhaust_the_localisers_memory_or_are_not_numbers_are_refused() {
        // The first was found by the `field_file` fuzz target: building its distance map
        // overflowed (and would have allocated beyond any machine).
        let base = preset_toml("international").unwrap();
        for (from, to, key) in [
            ("board_cm = [243.0, 182.0]", "board_cm = [4.4e45, 182.0]", "board_cm"),
            ("board_cm = [243.0, 182.0]", "board_cm = [nan, 182.0]", "board_cm"),
            ("max = [96.5, 66.0]", "max = [nan, 66.0]", "finite"),
            ("width_cm = 60.0", "width_cm = nan", "goals[0]"),
        ] {
            assert!(base.contains(from), "the preset holds `{from}`");
            let err = FieldModel::from_toml(&base.replacen(from, to, 1), "f.toml").unwrap_err().to_string();
            assert!(err.contains(key), "{to}: {err}");
        }
        let msl = FieldModel::preset("msl").expect("the largest preset stays within the bound");
        assert!(msl.board_cm[0] <= model::MAX_BOARD_CM);
    }
}
