//! Import of the 2020 system's `omicam.ini` into our config: thresholds, crop, masks, mirror
//! radius, and the `mirrorModel` polynomial expression parsed into coefficients.

use std::collections::HashMap;

use crate::config::{ClassRole, Config};
use crate::frame::CropRect;
use crate::vision::{ColourBox, ColourSpace, DewarpModel};

/// The 2020 system's compile-time goal downscale factor.
pub const GOAL_DOWNSCALE_2020: f64 = 0.3;

/// Why an INI file could not be imported; each names the line and key.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum IniError {
    /// A line that is not `[section]`, `key = value`, a comment or blank.
    #[error("line {line}: expected `[section]` or `key = value`, got `{text}`")]
    Syntax {
        /// 1-based line number.
        line: usize,
        /// The line.
        text: String,
    },
    /// A required key is absent.
    #[error("missing key `{0}`")]
    Missing(String),
    /// A value does not have the expected form.
    #[error("line {line}: `{key}`: {reason}")]
    Value {
        /// 1-based line number.
        line: usize,
        /// Section-qualified key.
        key: String,
        /// What was expected.
        reason: String,
    },
}

struct Ini {
    values: HashMap<String, (usize, String)>,
}

impl Ini {
    fn parse(text: &str) -> Result<Self, IniError> {
        let mut section = String::new();
        let mut values = HashMap::new();
        for (i, raw) in text.lines().enumerate() {
            let line = raw.trim();
            if line.is_empty() || line.starts_with('#') || line.starts_with(';') {
                continue;
            }
            if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
                section = name.trim().to_string();
                continue;
            }
            let Some((k, v)) = line.split_once('=') else {
                return Err(IniError::Syntax { line: i + 1, text: raw.to_string() });
            };
            values.insert(format!("{section}.{}", k.trim()), (i + 1, v.trim().to_string()));
        }
        Ok(Self { values })
    }

    fn get(&self, key: &str) -> Result<&(usize, String), IniError> {
        self.values.get(key).ok_or_else(|| IniError::Missing(key.to_string()))
    }

    fn numbers<const N: usize>(&self, key: &str) -> Result<[f64; N], IniError> {
        let (line, v) = self.get(key)?;
        let parts: Vec<&str> = v.split(',').map(str::trim).collect();
        let err = |reason: String| IniError::Value { line: *line, key: key.to_string(), reason };
        if parts.len() != N {
            return Err(err(format!("expected {N} comma-separated numbers, got `{v}`")));
        }
        let mut out = [0.0; N];
        for (o, p) in out.iter_mut().zip(parts) {
            *o = p.parse().map_err(|_| err(format!("`{p}` is not a number")))?;
        }
        Ok(out)
    }

    fn rgb(&self, key: &str) -> Result<[u8; 3], IniError> {
        let v = self.numbers::<3>(key)?;
        let line = self.get(key)?.0;
        let mut out = [0u8; 3];
        for (o, x) in out.iter_mut().zip(v) {
            if !(0.0..=255.0).contains(&x) || x.fract() != 0.0 {
                return Err(IniError::Value { line, key: key.into(), reason: format!("{x} is not 0-255") });
            }
            *o = x as u8;
        }
        Ok(out)
    }
}

/// Parses a polynomial in `x` such as `-13.09 + 0.19 * x + 4.6e-4 * x^2` into coefficients,
/// lowest power first.
pub fn parse_polynomial(expr: &str) -> Result<Vec<f64>, String> {
    let s: String = expr.chars().filter(|c| !c.is_whitespace()).collect();
    if s.is_empty() {
        return Err("empty expression".into());
    }
    // Split into signed terms at + or - that are not part of an exponent (1e-5).
    let mut terms = Vec::new();
    let mut start = 0;
    let bytes = s.as_bytes();
    for i in 1..bytes.len() {
        if (bytes[i] == b'+' || bytes[i] == b'-') && !matches!(bytes[i - 1], b'e' | b'E' | b'^' | b'*') {
            terms.push(&s[start..i]);
            start = i;
        }
    }
    terms.push(&s[start..]);
    let mut coeffs: Vec<f64> = Vec::new();
    for t in terms {
        let t = t.strip_prefix('+').unwrap_or(t);
        let (coef, power) = match t.find('x') {
            None => (t.to_string(), 0usize),
            Some(pos) => {
                let before = t[..pos].trim_end_matches('*');
                let after = &t[pos + 1..];
                let power = if after.is_empty() {
                    1
                } else {
                    after
                        .strip_prefix('^')
                        .and_then(|p| p.parse::<usize>().ok())
                        .ok_or_else(|| format!("bad power in term `{t}`"))?
                };
                let coef = match before {
                    "" | "+" => "1".to_string(),
                    "-" => "-1".to_string(),
                    b => b.to_string(),
                };
                (coef, power)
            }
        };
        let c: f64 = coef.parse().map_err(|_| format!("`{coef}` in term `{t}` is not a number"))?;
        if power > 7 {
            return Err(format!("term `{t}`: powers above 7 are not supported"));
        }
        if coeffs.len() <= power {
            coeffs.resize(power + 1, 0.0);
        }
        coeffs[power] += c;
    }
    Ok(coeffs)
}

/// Converts a 2020 `omicam.ini` into our config, starting from our defaults for what it lacks.
///
/// The 2020 mirror mask sat at the crop centre, so the imported `mirror_centre_px` is the crop
/// centre (integer division, as the 2020 code did); measure and correct it afterwards.
pub fn import_ini(text: &str) -> Result<Config, IniError> {
    let ini = Ini::parse(text)?;
    let mut cfg = Config::default();
    let [x, y, w, h] = ini.numbers::<4>("Vision.cropRect")?;
    cfg.vision.crop = CropRect { x: x as u32, y: y as u32, width: w as u32, height: h as u32 };
    cfg.vision.mirror_centre_px = [f64::from(w as u32 / 2), f64::from(h as u32 / 2)];
    cfg.vision.mirror_radius_px = ini.numbers::<1>("Vision.mirrorRadius")?[0];
    cfg.vision.robot_mask_radius_px = ini.numbers::<1>("Vision.robotMaskRadius")?[0];
    let (line, model) = ini.get("Vision.mirrorModel")?;
    let coefficients = parse_polynomial(model).map_err(|reason| IniError::Value {
        line: *line,
        key: "Vision.mirrorModel".into(),
        reason,
    })?;
    cfg.vision.dewarp = DewarpModel::Polynomial { coefficients };
    // The 2020 robot's viewpoint height is not recorded and its model was fitted to tape on the
    // floor: no raised-object correction until the user measures the height.
    cfg.vision.camera_height_cm = None;
    let roles = [
        (ClassRole::Ball, "Ball"),
        (ClassRole::YellowGoal, "Yellow"),
        (ClassRole::BlueGoal, "Blue"),
        (ClassRole::Line, "Line"),
    ];
    for (role, stem) in roles {
        let min = ini.rgb(&format!("Thresholds.min{stem}"))?;
        let max = ini.rgb(&format!("Thresholds.max{stem}"))?;
        if let Some(c) = cfg.vision.classes.iter_mut().find(|c| c.role() == role) {
            c.role = Some(role);
            c.space = ColourSpace::Rgb;
            c.boxes = vec![ColourBox::rgb(min, max)];
            c.exclude.clear();
            // The 2020 pipeline: goals on a 0.3 nearest-neighbour downscale, the robot masked
            // for lines only.
            c.downscale = if stem == "Yellow" || stem == "Blue" { GOAL_DOWNSCALE_2020 } else { 1.0 };
            c.robot_mask = stem == "Line";
        }
    }
    Ok(cfg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_2020_model_expression() {
        let c = parse_polynomial(
            "-13.095322188640901 + 0.1934477257439889 * x + 0.0004631806201315 * x^2 - 0.0000050016525762 * x^3 + 0.0000000034877769 * x^4 + 0.0000000000585543 * x^5",
        )
        .unwrap();
        assert_eq!(c.len(), 6);
        assert!((c[0] + 13.095322188640901).abs() < 1e-12);
        assert!((c[3] + 0.0000050016525762).abs() < 1e-18);
        assert_eq!(parse_polynomial("2x^2 - x + 1e-3").unwrap(), vec![1e-3, -1.0, 2.0]);
        assert!(parse_polynomial("x^9").is_err());
        assert!(parse_polynomial("3 * y").is_err());
    }

    #[test]
    fn imports_thresholds_geometry_and_model() {
        let text = "[Thresholds]\nminBall = 125,53,51\nmaxBall = 255,125,150\nminYellow=1,2,3\nmaxYellow=4,5,6\nminBlue=1,1,1\nmaxBlue=2,2,2\nminLine=9,9,9\nmaxLine=10,10,10\n[Vision]\ncropRect = 248,6,791,711\nrobotMaskRadius = 140\nmirrorRadius = 384\nmirrorModel = 1 + 2*x\n";
        let cfg = import_ini(text).unwrap();
        assert!(cfg.validate().is_empty(), "{:?}", cfg.validate());
        assert_eq!(cfg.vision.crop, CropRect { x: 248, y: 6, width: 791, height: 711 });
        assert_eq!(cfg.vision.mirror_centre_px, [395.0, 355.0]);
        assert_eq!(cfg.vision.classes[0].boxes, vec![ColourBox::rgb([125, 53, 51], [255, 125, 150])]);
        assert_eq!(cfg.vision.camera_height_cm, None);
        assert_eq!(cfg.vision.dewarp, DewarpModel::Polynomial { coefficients: vec![1.0, 2.0] });
    }

    #[test]
    fn errors_name_line_and_key() {
        let err = import_ini("[Vision]\ncropRect = 1,2,3\n").unwrap_err();
        assert_eq!(err.to_string(), "line 2: `Vision.cropRect`: expected 4 comma-separated numbers, got `1,2,3`");
        assert_eq!(
            import_ini("[Vision]\nnonsense\n").unwrap_err(),
            IniError::Syntax { line: 2, text: "nonsense".into() }
        );
    }
}
