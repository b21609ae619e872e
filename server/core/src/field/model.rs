//! Field geometry: the board, its painted lines as centre-line primitives, goals and walls.
//!
//! Coordinates follow [`crate::coords`]: origin at the field centre, +x toward the blue goal,
//! +y to the left, centimetres.

use serde::Deserialize;

/// An RGB colour as written in TOML, `[r, g, b]`.
pub type Rgb = [u8; 3];

/// Why a field definition could not be used.
#[derive(Debug, thiserror::Error)]
pub enum FieldError {
    /// The TOML does not parse or has unknown or missing keys.
    #[error("field {source_name}: {message}")]
    Parse {
        /// File or preset name.
        source_name: String,
        /// What the parser said, with line and column.
        message: String,
    },
    /// A value is out of range.
    #[error("field {source_name}: `{key}` {problem}")]
    Invalid {
        /// File or preset name.
        source_name: String,
        /// The offending key.
        key: String,
        /// What was expected.
        problem: String,
    },
    /// No preset has this name.
    #[error("no field preset `{0}`: expected one of {list}", list = super::PRESET_NAMES.join(", "))]
    UnknownPreset(String),
    /// A field file could not be read.
    #[error("cannot read field file {path}: {error}")]
    Read {
        /// File path.
        path: std::path::PathBuf,
        /// OS error.
        error: std::io::Error,
    },
}

/// One painted line, described by its centre line; the field's `line_width_cm` gives its width.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum LineShape {
    /// A straight segment.
    Segment {
        /// Start point.
        from: [f64; 2],
        /// End point.
        to: [f64; 2],
    },
    /// A circular arc, counter-clockwise from `from_deg` to `to_deg`.
    Arc {
        /// Centre.
        centre: [f64; 2],
        /// Radius of the centre line.
        radius: f64,
        /// Start angle, degrees counter-clockwise from +x.
        from_deg: f64,
        /// End angle (greater than the start).
        to_deg: f64,
    },
    /// A full circle (the centre circle).
    Circle {
        /// Centre.
        centre: [f64; 2],
        /// Radius of the centre line.
        radius: f64,
    },
    /// An axis-aligned rectangle (the outer line).
    Rectangle {
        /// Lower-left corner of the centre line.
        min: [f64; 2],
        /// Upper-right corner of the centre line.
        max: [f64; 2],
    },
    /// A penalty area against a goal line: open on the goal line, its two field-side corners
    /// rounded.
    PenaltyArea {
        /// x of the goal line (negative: the yellow end, the box opens toward +x).
        goal_line_x: f64,
        /// Depth from the goal line to the far side, centre lines.
        depth: f64,
        /// Width across the field, centre lines.
        width: f64,
        /// Radius of the two field-side corners (0 = square).
        corner_radius: f64,
    },
    /// A filled spot (centre or penalty mark) of this radius.
    Spot {
        /// Centre.
        centre: [f64; 2],
        /// Radius of the painted disc.
        radius: f64,
    },
}

/// A geometric primitive the distance map and rasteriser work on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Primitive {
    /// Segment from `a` to `b`.
    Segment {
        /// Start.
        a: [f64; 2],
        /// End.
        b: [f64; 2],
    },
    /// Arc about `c` of radius `r` from angle `start` sweeping `sweep` radians counter-clockwise.
    Arc {
        /// Centre.
        c: [f64; 2],
        /// Radius.
        r: f64,
        /// Start angle, radians.
        start: f64,
        /// Sweep, radians, in (0, 2 pi].
        sweep: f64,
    },
    /// A point (a spot's centre); `radius` is its painted radius.
    Point {
        /// Centre.
        c: [f64; 2],
        /// Painted radius.
        radius: f64,
    },
}

impl Primitive {
    /// Distance from `p` to the primitive's centre line and the nearest point on it.
    pub fn nearest(&self, p: [f64; 2]) -> (f64, [f64; 2]) {
        match *self {
            Primitive::Segment { a, b } => {
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                let len2 = dx * dx + dy * dy;
                let t =
                    if len2 > 0.0 { (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
                let q = [a[0] + t * dx, a[1] + t * dy];
                ((p[0] - q[0]).hypot(p[1] - q[1]), q)
            }
            Primitive::Arc { c, r, start, sweep } => {
                let (vx, vy) = (p[0] - c[0], p[1] - c[1]);
                let ang = vy.atan2(vx);
                let rel = (ang - start).rem_euclid(std::f64::consts::TAU);
                if rel <= sweep {
                    let n = vx.hypot(vy);
                    let q = if n > 0.0 { [c[0] + vx / n * r, c[1] + vy / n * r] } else { [c[0] + r, c[1]] };
                    ((n - r).abs(), q)
                } else {
                    let e0 = [c[0] + r * start.cos(), c[1] + r * start.sin()];
                    let e1 = [c[0] + r * (start + sweep).cos(), c[1] + r * (start + sweep).sin()];
                    let d0 = (p[0] - e0[0]).hypot(p[1] - e0[1]);
                    let d1 = (p[0] - e1[0]).hypot(p[1] - e1[1]);
                    if d0 <= d1 { (d0, e0) } else { (d1, e1) }
                }
            }
            Primitive::Point { c, .. } => ((p[0] - c[0]).hypot(p[1] - c[1]), c),
        }
    }

    /// Axis-aligned bounds of the centre line, `[min_x, min_y, max_x, max_y]`.
    pub fn bounds(&self) -> [f64; 4] {
        match *self {
            Primitive::Segment { a, b } => [a[0].min(b[0]), a[1].min(b[1]), a[0].max(b[0]), a[1].max(b[1])],
            // The full circle's box: loose for short arcs, which only costs a few cells.
            Primitive::Arc { c, r, .. } => [c[0] - r, c[1] - r, c[0] + r, c[1] + r],
            Primitive::Point { c, radius } => [c[0] - radius, c[1] - radius, c[0] + radius, c[1] + radius],
        }
    }

    /// Half the painted width of this primitive on a field with `line_width_cm` lines.
    pub fn half_width(&self, line_width_cm: f64) -> f64 {
        match *self {
            Primitive::Point { radius, .. } => radius,
            _ => line_width_cm / 2.0,
        }
    }
}

impl LineShape {
    /// The primitives this shape is made of.
    pub fn primitives(&self) -> Vec<Primitive> {
        use std::f64::consts::{FRAC_PI_2, TAU};
        match *self {
            LineShape::Segment { from, to } => vec![Primitive::Segment { a: from, b: to }],
            LineShape::Arc { centre, radius, from_deg, to_deg } => vec![Primitive::Arc {
                c: centre,
                r: radius,
                start: from_deg.to_radians(),
                sweep: (to_deg - from_deg).to_radians(),
            }],
            LineShape::Circle { centre, radius } => {
                vec![Primitive::Arc { c: centre, r: radius, start: 0.0, sweep: TAU }]
            }
            LineShape::Rectangle { min, max } => {
                let c = [[min[0], min[1]], [max[0], min[1]], [max[0], max[1]], [min[0], max[1]]];
                (0..4).map(|i| Primitive::Segment { a: c[i], b: c[(i + 1) % 4] }).collect()
            }
            LineShape::PenaltyArea { goal_line_x, depth, width, corner_radius } => {
                // Built for the -x end, then mirrored for the +x end.
                let s = if goal_line_x < 0.0 { 1.0 } else { -1.0 };
                let (g, hw, cr) = (goal_line_x, width / 2.0, corner_radius);
                let far = g + s * depth;
                let mut out = vec![
                    Primitive::Segment { a: [g, hw], b: [far - s * cr, hw] },
                    Primitive::Segment { a: [far, hw - cr], b: [far, -hw + cr] },
                    Primitive::Segment { a: [far - s * cr, -hw], b: [g, -hw] },
                ];
                if cr > 0.0 {
                    // Corner arcs: at the -x end the upper corner sweeps from 0 to 90 degrees.
                    let (upper, lower) = if s > 0.0 { (0.0, -FRAC_PI_2) } else { (FRAC_PI_2, std::f64::consts::PI) };
                    out.push(Primitive::Arc { c: [far - s * cr, hw - cr], r: cr, start: upper, sweep: FRAC_PI_2 });
                    out.push(Primitive::Arc { c: [far - s * cr, -hw + cr], r: cr, start: lower, sweep: FRAC_PI_2 });
                }
                out
            }
            LineShape::Spot { centre, radius } => vec![Primitive::Point { c: centre, radius }],
        }
    }
}

/// Which goal: colours follow RoboCup Junior (blue at +x, yellow at -x).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalColour {
    /// The yellow goal.
    Yellow,
    /// The blue goal.
    Blue,
}

impl GoalColour {
    /// The vision class name that detects this goal.
    pub fn class_name(self) -> &'static str {
        match self {
            GoalColour::Yellow => "yellow_goal",
            GoalColour::Blue => "blue_goal",
        }
    }
}

/// A goal: an open box behind the goal line, coloured inside.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Goal {
    /// Which goal this is.
    pub colour: GoalColour,
    /// x of the mouth (the goal line's centre); the box extends away from the field centre.
    pub mouth_x_cm: f64,
    /// Inside width of the mouth.
    pub width_cm: f64,
    /// Inside depth behind the mouth.
    pub depth_cm: f64,
    /// Height of the walls.
    pub height_cm: f64,
    /// Colour of the inside walls.
    pub inside_rgb: Rgb,
    /// Colour of the outside of the walls and the roof.
    pub outside_rgb: Rgb,
    /// Thickness of the walls.
    #[serde(default = "default_goal_wall")]
    pub wall_cm: f64,
}

fn default_goal_wall() -> f64 {
    1.0
}

impl Goal {
    /// +1 for a goal at +x, -1 at -x: the direction from the mouth into the goal.
    pub fn outward(&self) -> f64 {
        if self.mouth_x_cm >= 0.0 { 1.0 } else { -1.0 }
    }

    /// Field position of the mouth's centre (what a robot aims at).
    pub fn mouth_centre(&self) -> [f64; 2] {
        [self.mouth_x_cm, 0.0]
    }

    /// Bearing of the mouth's centre seen from `pose`, degrees counter-clockwise from ahead:
    /// where the vision should see this goal.
    pub fn bearing_from_deg(&self, pose: &crate::coords::Pose) -> f64 {
        let rel = pose.robot_from_field(self.mouth_centre());
        crate::coords::bearing_deg(rel[0], rel[1])
    }
}

/// The walls around the board.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Walls {
    /// Height above the floor.
    pub height_cm: f64,
    /// Colour.
    pub rgb: Rgb,
}

/// Surface colours of the field.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct FieldColours {
    /// The carpet.
    pub grass: Rgb,
    /// Painted lines.
    pub line: Rgb,
    /// What a ray sees above the walls (the hall).
    pub hall: Rgb,
}

/// The longest side of a board a field file may give, cm.
pub const MAX_BOARD_CM: f64 = 3000.0;
/// Most lines, and most goals, in one field.
pub const MAX_SHAPES: usize = 256;

/// A whole field: geometry from TOML under `assets/fields/`.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct FieldModel {
    /// Short name (the preset name).
    pub name: String,
    /// One line on what it is and where its numbers come from.
    pub description: String,
    /// Board size including the outer area, `[length along x, width along y]`.
    pub board_cm: [f64; 2],
    /// Width of every painted line.
    pub line_width_cm: f64,
    /// Painted lines.
    pub lines: Vec<LineShape>,
    /// Goals.
    pub goals: Vec<Goal>,
    /// Board walls; absent for fields without walls.
    pub walls: Option<Walls>,
    /// Surface colours.
    pub colours: FieldColours,
}

impl FieldModel {
    /// Parses and checks a field from TOML; `source_name` names it in errors.
    pub fn from_toml(text: &str, source_name: &str) -> Result<Self, FieldError> {
        let field: FieldModel = toml::from_str(text)
            .map_err(|e| FieldError::Parse { source_name: source_name.to_string(), message: e.to_string() })?;
        field.validate(source_name)?;
        Ok(field)
    }

    /// The field as TOML that [`FieldModel::from_toml`] reads back (what a server sends a client).
    pub fn to_toml(&self) -> String {
        // Every field is a plain number, string, array or table: serialising cannot fail.
        toml::to_string(self).unwrap_or_default()
    }

    /// Reads a field TOML file.
    pub fn load(path: &std::path::Path) -> Result<Self, FieldError> {
        let text = std::fs::read_to_string(path).map_err(|error| FieldError::Read { path: path.into(), error })?;
        Self::from_toml(&text, &path.display().to_string())
    }

    fn validate(&self, source_name: &str) -> Result<(), FieldError> {
        let bad = |key: &str, problem: &str| {
            Err(FieldError::Invalid { source_name: source_name.into(), key: key.into(), problem: problem.into() })
        };
        // The largest board: an MSL field (24 x 16 m) with room to spare. The localiser keeps a
        // map per centimetre of the board, so a size is also a memory bound.
        if !self.board_cm.iter().all(|&l| l > 0.0 && l <= MAX_BOARD_CM) {
            return bad("board_cm", &format!("must be two lengths in (0, {MAX_BOARD_CM}] cm"));
        }
        if self.lines.len() > MAX_SHAPES || self.goals.len() > MAX_SHAPES {
            return bad("lines", &format!("a field holds at most {MAX_SHAPES} lines and {MAX_SHAPES} goals"));
        }
        if self.name.len() > 64 || self.description.len() > 1024 {
            return bad("name", "name at most 64 characters, description at most 1024");
        }
        if !(self.line_width_cm > 0.0 && self.line_width_cm < 50.0) {
            return bad("line_width_cm", "must be in (0, 50) cm");
        }
        let [hx, hy] = self.half_board();
        for (i, p) in self.primitives().iter().enumerate() {
            let b = p.bounds();
            if !b.iter().all(|v| v.is_finite()) {
                return bad(&format!("lines (primitive {i})"), "needs finite coordinates");
            }
            if b[0] < -hx - 1e-9 || b[2] > hx + 1e-9 || b[1] < -hy - 1e-9 || b[3] > hy + 1e-9 {
                return bad(&format!("lines (primitive {i})"), "lies outside the board");
            }
            if let Primitive::Arc { r, sweep, .. } = p
                && (*r <= 0.0 || *sweep <= 0.0)
            {
                return bad(&format!("lines (primitive {i})"), "needs a positive radius and to_deg > from_deg");
            }
        }
        for (i, g) in self.goals.iter().enumerate() {
            let sizes = [g.width_cm, g.depth_cm, g.height_cm];
            if !(sizes.iter().all(|&l| l > 0.0 && l <= MAX_BOARD_CM) && (0.0..=100.0).contains(&g.wall_cm)) {
                return bad(
                    &format!("goals[{i}]"),
                    "needs positive width_cm, depth_cm and height_cm, wall_cm in [0, 100]",
                );
            }
            if !(g.mouth_x_cm.is_finite() && g.width_cm <= 2.0 * hy) {
                return bad(&format!("goals[{i}]"), "needs a finite mouth_x_cm and a width within the board");
            }
            if g.mouth_x_cm.abs() + g.depth_cm + g.wall_cm > hx + 1e-9 {
                return bad(&format!("goals[{i}].depth_cm"), "puts the goal's back wall beyond the board");
            }
        }
        Ok(())
    }

    /// Half the board size.
    pub fn half_board(&self) -> [f64; 2] {
        [self.board_cm[0] / 2.0, self.board_cm[1] / 2.0]
    }

    /// Every line as primitives, in definition order.
    pub fn primitives(&self) -> Vec<Primitive> {
        self.lines.iter().flat_map(LineShape::primitives).collect()
    }

    /// Distance from `p` to the nearest line centre (no cap), with the nearest point.
    pub fn nearest_line(&self, p: [f64; 2]) -> (f64, [f64; 2]) {
        self.primitives().iter().map(|q| q.nearest(p)).fold((f64::INFINITY, p), |a, b| if b.0 < a.0 { b } else { a })
    }

    /// Whether `p` is on paint (within half a line width of a centre line, or inside a spot).
    pub fn is_line(&self, p: [f64; 2]) -> bool {
        self.primitives().iter().any(|q| q.nearest(p).0 <= q.half_width(self.line_width_cm))
    }

    /// The goal of a colour, if the field has one.
    pub fn goal(&self, colour: GoalColour) -> Option<&Goal> {
        self.goals.iter().find(|g| g.colour == colour)
    }
}
