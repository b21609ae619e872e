//! Raised things in the scene (ball, goals, robots, hands) and how a viewing ray meets them.

use omicam_core::field::{FieldModel, GoalColour};

/// What an object is, for ground truth.
#[derive(Debug, Clone, PartialEq)]
pub enum ObjectKind {
    /// The ball.
    Ball,
    /// A goal.
    Goal(GoalColour),
    /// Another robot (index into the scene's robots).
    Robot(usize),
    /// A hand (index into the scene's hands).
    Hand(usize),
}

impl ObjectKind {
    /// Class name in ground truth (`ball`, `yellow_goal`, `blue_goal`, `robot`, `hand`).
    pub fn class(&self) -> &'static str {
        match self {
            ObjectKind::Ball => "ball",
            ObjectKind::Goal(c) => c.class_name(),
            ObjectKind::Robot(_) => "robot",
            ObjectKind::Hand(_) => "hand",
        }
    }
}

/// An axis-aligned box with one face coloured as the inside.
#[derive(Debug, Clone, Copy)]
pub struct Panel {
    /// Lower corner.
    pub min: [f64; 3],
    /// Upper corner.
    pub max: [f64; 3],
    /// Outward normal of the face that shows the inside colour.
    pub inside_normal: [f64; 3],
}

/// The shape of an object.
#[derive(Debug, Clone)]
pub enum Shape {
    /// A sphere.
    Sphere {
        /// Centre.
        c: [f64; 3],
        /// Radius.
        r: f64,
    },
    /// A vertical cylinder from `z0` to `z1`.
    Cylinder {
        /// Axis position.
        c: [f64; 2],
        /// Radius.
        r: f64,
        /// Bottom height.
        z0: f64,
        /// Top height.
        z1: f64,
    },
    /// Thin wall panels (a goal).
    Panels(Vec<Panel>),
}

/// An object in one frame.
#[derive(Debug, Clone)]
pub struct Object {
    /// What it is.
    pub kind: ObjectKind,
    /// Its shape in field coordinates.
    pub shape: Shape,
    /// Main colour (a goal's inside).
    pub rgb: [f32; 3],
    /// Second colour (a goal's outside, a robot's top).
    pub rgb2: [f32; 3],
    /// Field position reported in ground truth.
    pub field_xy: [f64; 2],
    /// Bounding circle on the floor.
    pub bound_c: [f64; 2],
    /// Bounding circle radius.
    pub bound_r: f64,
    /// Highest point.
    pub top_z: f64,
}

/// A ray from the viewpoint: origin `o`, horizontal unit direction `u`, descending `tan` cm per
/// cm travelled; points are `o + s * (u, -tan)`.
#[derive(Debug, Clone, Copy)]
pub struct Ray {
    /// Origin `[x, y, z]`.
    pub o: [f64; 3],
    /// Horizontal unit direction.
    pub u: [f64; 2],
    /// Descent per unit horizontal distance.
    pub tan: f64,
}

/// Where a ray meets an object: horizontal distance and the colour seen there (before light).
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    /// Horizontal distance from the viewpoint.
    pub s: f64,
    /// Shaded colour.
    pub rgb: [f32; 3],
    /// Field point hit (for the light gradient).
    pub xy: [f64; 2],
    /// The hit shows the object's identifying colour (a goal's inside, not its black outside):
    /// only these pixels count in ground truth.
    pub primary: bool,
}

fn scale(c: [f32; 3], k: f64) -> [f32; 3] {
    c.map(|v| (f64::from(v) * k) as f32)
}

impl Object {
    /// Where `ray` first meets this object, if it does.
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        let [ox, oy, oz] = ray.o;
        let [ux, uy] = ray.u;
        let t = ray.tan;
        match self.shape {
            Shape::Sphere { c, r } => {
                let (dx, dy, dz) = (ox - c[0], oy - c[1], oz - c[2]);
                let a = 1.0 + t * t;
                let b = 2.0 * (ux * dx + uy * dy - t * dz);
                let cc = dx * dx + dy * dy + dz * dz - r * r;
                let disc = b * b - 4.0 * a * cc;
                if disc < 0.0 {
                    return None;
                }
                let s = (-b - disc.sqrt()) / (2.0 * a);
                if s <= 0.0 {
                    return None;
                }
                let nz = (oz - t * s - c[2]) / r;
                // Lit from above: the top is brightest.
                Some(Hit { s, rgb: scale(self.rgb, 0.86 + 0.14 * nz), xy: [ox + ux * s, oy + uy * s], primary: true })
            }
            Shape::Cylinder { c, r, z0, z1 } => {
                let (dx, dy) = (ox - c[0], oy - c[1]);
                let b = ux * dx + uy * dy;
                let cc = dx * dx + dy * dy - r * r;
                let disc = b * b - cc;
                if disc < 0.0 {
                    return None;
                }
                let root = disc.sqrt();
                let (s1, s2) = (-b - root, -b + root);
                if s2 <= 0.0 {
                    return None;
                }
                let s1 = s1.max(0.0);
                let z = oz - t * s1;
                if z >= z0 && z <= z1 {
                    let p = [ox + ux * s1, oy + uy * s1];
                    let n = [(p[0] - c[0]) / r, (p[1] - c[1]) / r];
                    // Side lit by a light toward +x+y: a visible shading gradient round the body.
                    let lambert = (n[0] * 0.6 + n[1] * 0.8).max(0.0);
                    return Some(Hit { s: s1, rgb: scale(self.rgb, 0.72 + 0.28 * lambert), xy: p, primary: true });
                }
                if z > z1 && t > 0.0 {
                    let s_top = (oz - z1) / t;
                    if s_top >= s1 && s_top <= s2 {
                        return Some(Hit {
                            s: s_top,
                            rgb: self.rgb2,
                            xy: [ox + ux * s_top, oy + uy * s_top],
                            primary: true,
                        });
                    }
                }
                None
            }
            Shape::Panels(ref panels) => {
                let d = [ux, uy, -t];
                let mut best: Option<Hit> = None;
                for p in panels {
                    let (mut near, mut far, mut axis) = (0.0f64, f64::INFINITY, usize::MAX);
                    let mut miss = false;
                    #[allow(clippy::needless_range_loop)] // three axes of three arrays
                    for k in 0..3 {
                        if d[k].abs() < 1e-12 {
                            if ray.o[k] < p.min[k] || ray.o[k] > p.max[k] {
                                miss = true;
                                break;
                            }
                            continue;
                        }
                        let (a, b) = ((p.min[k] - ray.o[k]) / d[k], (p.max[k] - ray.o[k]) / d[k]);
                        let (a, b) = if a < b { (a, b) } else { (b, a) };
                        if a > near {
                            near = a;
                            axis = k;
                        }
                        far = far.min(b);
                    }
                    if miss || near > far || axis == usize::MAX || best.is_some_and(|h| h.s <= near) {
                        continue;
                    }
                    let mut normal = [0.0; 3];
                    normal[axis] = -d[axis].signum();
                    let inside = normal == p.inside_normal;
                    let rgb = if inside { scale(self.rgb, if axis == 0 { 1.0 } else { 0.9 }) } else { self.rgb2 };
                    best = Some(Hit { s: near, rgb, xy: [ox + ux * near, oy + uy * near], primary: inside });
                }
                best
            }
        }
    }
}

/// The two goals of a field as wall panels.
pub fn goals(field: &FieldModel) -> Vec<Object> {
    field
        .goals
        .iter()
        .map(|g| {
            let o = g.outward();
            let (m, d, w, hw, h) = (g.mouth_x_cm, g.depth_cm, g.wall_cm, g.width_cm / 2.0, g.height_cm);
            let xs = |a: f64, b: f64| if o > 0.0 { (a, b) } else { (-b, -a) };
            let (bx0, bx1) = xs(m.abs() + d, m.abs() + d + w);
            let (sx0, sx1) = xs(m.abs(), m.abs() + d + w);
            let panels = vec![
                Panel { min: [bx0, -hw - w, 0.0], max: [bx1, hw + w, h], inside_normal: [-o, 0.0, 0.0] },
                Panel { min: [sx0, hw, 0.0], max: [sx1, hw + w, h], inside_normal: [0.0, -1.0, 0.0] },
                Panel { min: [sx0, -hw - w, 0.0], max: [sx1, -hw, h], inside_normal: [0.0, 1.0, 0.0] },
            ];
            let cx = m + o * (d + w) / 2.0;
            Object {
                kind: ObjectKind::Goal(g.colour),
                shape: Shape::Panels(panels),
                rgb: g.inside_rgb.map(f32::from),
                rgb2: g.outside_rgb.map(f32::from),
                field_xy: g.mouth_centre(),
                bound_c: [cx, 0.0],
                bound_r: ((d + w) / 2.0).hypot(hw + w),
                top_z: h,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray_to(from: [f64; 3], to: [f64; 3]) -> Ray {
        let (dx, dy) = (to[0] - from[0], to[1] - from[1]);
        let s = dx.hypot(dy);
        Ray { o: from, u: [dx / s, dy / s], tan: (from[2] - to[2]) / s }
    }

    #[test]
    fn a_ray_aimed_at_the_ball_hits_its_near_surface() {
        let ball = Object {
            kind: ObjectKind::Ball,
            shape: Shape::Sphere { c: [50.0, 0.0, 3.7], r: 3.7 },
            rgb: [255.0, 105.0, 20.0],
            rgb2: [0.0; 3],
            field_xy: [50.0, 0.0],
            bound_c: [50.0, 0.0],
            bound_r: 3.7,
            top_z: 7.4,
        };
        let hit = ball.intersect(&ray_to([0.0, 0.0, 20.0], [50.0, 0.0, 3.7])).unwrap();
        assert!(hit.s > 46.0 && hit.s < 50.0, "{}", hit.s);
        assert!(ball.intersect(&ray_to([0.0, 0.0, 20.0], [50.0, 10.0, 3.7])).is_none());
    }

    #[test]
    fn looking_into_a_goal_shows_its_inside_colour() {
        let field = FieldModel::preset("international").unwrap();
        let goals = goals(&field);
        let blue = goals.iter().find(|g| g.kind == ObjectKind::Goal(GoalColour::Blue)).unwrap();
        // From the centre toward the back wall's inside face, low enough to pass under the top.
        let hit = blue.intersect(&ray_to([0.0, 0.0, 20.0], [104.9, 0.0, 5.0])).unwrap();
        assert_eq!(hit.rgb, [35.0, 85.0, 215.0]);
        // From behind the goal, outside colour.
        let hit = blue.intersect(&ray_to([115.0, 0.0, 20.0], [105.0, 0.0, 2.0])).unwrap();
        assert_eq!(hit.rgb, [24.0, 24.0, 28.0]);
    }
}
