//! A fitted model as the TOML a user pastes into `[vision]` or sends as a live edit.

use crate::vision::DewarpModel;

/// The config key of the mirror model.
pub const DEWARP_KEY: &str = "vision.dewarp";

/// A float as TOML: always with a `.` or an exponent (so it stays a float), shortest digits
/// that read back to the same value.
fn float(v: f64) -> String {
    format!("{v:?}")
}

fn list(values: &[f64]) -> String {
    values.iter().map(|v| float(*v)).collect::<Vec<_>>().join(", ")
}

/// The model as a TOML inline table, e.g. `{ kind = "exp", a = 1.7, b = 0.0132 }`.
pub fn inline_table(model: &DewarpModel) -> String {
    match model {
        DewarpModel::Polynomial { coefficients } => {
            format!("{{ kind = \"polynomial\", coefficients = [{}] }}", list(coefficients))
        }
        DewarpModel::Exp { a, b } => format!("{{ kind = \"exp\", a = {}, b = {} }}", float(*a), float(*b)),
        DewarpModel::ExpOffset { a, b, c } => {
            format!("{{ kind = \"exp_offset\", a = {}, b = {}, c = {} }}", float(*a), float(*b), float(*c))
        }
        DewarpModel::Tan { a1, a2 } => format!("{{ kind = \"tan\", a1 = {}, a2 = {} }}", float(*a1), float(*a2)),
        DewarpModel::Spline { points } => {
            let knots: Vec<String> = points.iter().map(|p| format!("[{}, {}]", float(p[0]), float(p[1]))).collect();
            format!("{{ kind = \"spline\", points = [{}] }}", knots.join(", "))
        }
    }
}

/// The `dewarp = ...` line for the `[vision]` section of a config file.
pub fn config_line(model: &DewarpModel) -> String {
    format!("dewarp = {}", inline_table(model))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_model_reads_back_exactly() {
        #[derive(serde::Deserialize)]
        struct Vision {
            dewarp: DewarpModel,
        }
        for m in [
            DewarpModel::Polynomial { coefficients: vec![171.81197158828093, -6.0, 1.5919011410867696e-6, -1.8e-9] },
            DewarpModel::Exp { a: 1.0, b: 0.013226 },
            DewarpModel::ExpOffset { a: 4.0, b: 0.011, c: -12.5 },
            DewarpModel::Tan { a1: 12.0, a2: 0.0045 },
            DewarpModel::Spline { points: vec![[109.59242674564699, 5.0], [133.5, 10.0]] },
        ] {
            let line = config_line(&m);
            let back: Vision = toml::from_str(&line).unwrap_or_else(|e| panic!("{line}: {e}"));
            assert_eq!(back.dewarp, m, "{line}");
        }
        assert_eq!(
            inline_table(&DewarpModel::Exp { a: 1.0, b: 1e-10 }),
            "{ kind = \"exp\", a = 1.0, b = 1e-10 }",
            "whole numbers stay floats; tiny ones use an exponent"
        );
    }
}
