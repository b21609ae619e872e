//! The field view: a top-down drawing of the robot's field with every connected robot on it (pose,
//! heading, uncertainty ellipse, trail, status), the ball fused from their sightings, and for the
//! selected robot the evidence its pose rests on (line points by residual, rays, the prediction
//! and its bound, the optimiser's path, obstacles, the cost heatmap).
//!
//! Scroll zooms about the pointer, a secondary or middle drag (or a primary drag on empty floor)
//! pans, a double-click fits the field; a primary drag on a robot places it, and scrolling while
//! dragging turns it.

use egui::{Color32, ColorImage, Pos2, Rect, RichText, Shape, Stroke, TextureHandle, TextureOptions, Vec2, pos2, vec2};
use egui_plot::{Line, Plot, VLine};
use omicam::field::{FieldModel, GoalColour, Primitive};
use omicam_protocol::pb;

use crate::field_track::{Evidence, FieldPose, FieldTrack, ellipse, fuse_ball};

/// A robot's body radius on the field, cm (RoboCup Junior robots are at most 22 cm across).
pub const ROBOT_RADIUS_CM: f64 = 11.0;
/// A line point within this distance of a line counts as an inlier (the solver's default).
const INLIER_CM: f64 = 4.0;
/// Residuals at or above this are drawn in the scale's last colour, cm.
const RESIDUAL_SCALE_CM: f64 = 10.0;

/// One robot as the field view draws it.
pub struct RobotOnField<'a> {
    /// Its place in the app's robot list.
    pub index: usize,
    /// Its name.
    pub name: &'a str,
    /// Its colour in the list and on the field.
    pub colour: Color32,
    /// Whether it is connected (a disconnected robot is drawn grey, at its last pose).
    pub connected: bool,
    /// Whether the app holds its token (placing needs it).
    pub can_control: bool,
    /// Its localisation over time.
    pub track: &'a FieldTrack,
}

/// What the user did on the field.
#[derive(Debug, Clone, PartialEq)]
pub enum FieldAction {
    /// Dropped a robot here: place it (the pose command).
    Place {
        /// The robot's index.
        robot: usize,
        /// Where.
        pose: FieldPose,
    },
    /// Drop the selected robot's pose and search again.
    Relocalise,
    /// Ask the selected robot for a cost heatmap around its pose.
    Heatmap,
    /// Select another robot.
    Select(usize),
}

/// Which evidence of the selected robot is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Toggles {
    /// Observed line points, by residual.
    pub line_points: bool,
    /// Obstacle rays, observed against expected.
    pub rays: bool,
    /// The prediction and the solver's bound around it.
    pub estimate: bool,
    /// The optimiser's iterates.
    pub path: bool,
    /// Obstacles.
    pub obstacles: bool,
    /// The cost heatmap.
    pub heatmap: bool,
    /// Trails of every robot.
    pub trails: bool,
    /// Lines from the robot to the goals it sees, and the pose they imply.
    pub goal_lines: bool,
    /// A 10 cm grid.
    pub grid: bool,
}

impl Default for Toggles {
    fn default() -> Self {
        Self {
            line_points: true,
            rays: false,
            estimate: true,
            path: false,
            obstacles: true,
            heatmap: true,
            trails: true,
            goal_lines: true,
            grid: false,
        }
    }
}

/// Where a robot was drawn on the last frame (what tests and clicks read back).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrawnRobot {
    /// The robot's index.
    pub index: usize,
    /// The frame its pose is from.
    pub frame_number: u64,
    /// The pose drawn.
    pub pose: FieldPose,
    /// Its centre on screen.
    pub screen: Pos2,
}

/// Field cm to screen points and back, for one frame's drawing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldTransform {
    centre: Pos2,
    /// Screen points per cm.
    pub scale: f32,
}

impl FieldTransform {
    /// A field point on screen (+y up).
    pub fn to_screen(&self, p: [f64; 2]) -> Pos2 {
        pos2(self.centre.x + p[0] as f32 * self.scale, self.centre.y - p[1] as f32 * self.scale)
    }

    /// A screen point on the field.
    pub fn to_field(&self, q: Pos2) -> [f64; 2] {
        [f64::from((q.x - self.centre.x) / self.scale), f64::from((self.centre.y - q.y) / self.scale)]
    }
}

/// The cost heatmap of one robot's frame, as a texture.
struct Heatmap {
    robot: usize,
    map: pb::Costmap,
    texture: TextureHandle,
    /// The minimum, 10th percentile, median and maximum cost.
    range: [f32; 4],
}

struct Drag {
    robot: usize,
    pose: FieldPose,
}

/// The field view's state.
pub struct FieldView {
    /// Zoom over the fitted field (1 = the whole board fits).
    pub zoom: f32,
    /// Pan in screen points.
    pub pan: Vec2,
    /// What is drawn.
    pub show: Toggles,
    /// Seconds of trail.
    pub trail_s: f64,
    /// A held frame of the selected robot to show instead of its newest (from a click on a plot).
    pub inspect: Option<u64>,
    /// Robots as drawn on the last frame.
    pub drawn: Vec<DrawnRobot>,
    /// The ball as fused from every robot's sighting on the last frame, and who saw it.
    pub fused_ball: Option<([f64; 2], Vec<usize>)>,
    /// The pointer's field position on the last frame.
    pub pointer_cm: Option<[f64; 2]>,
    transform: Option<FieldTransform>,
    drag: Option<Drag>,
    heatmap: Option<Heatmap>,
    /// Why the last heatmap request failed.
    pub heatmap_error: Option<String>,
}

impl Default for FieldView {
    fn default() -> Self {
        Self {
            zoom: 1.0,
            pan: Vec2::ZERO,
            show: Toggles::default(),
            trail_s: 5.0,
            inspect: None,
            drawn: Vec::new(),
            fused_ball: None,
            pointer_cm: None,
            transform: None,
            drag: None,
            heatmap: None,
            heatmap_error: None,
        }
    }
}

impl FieldView {
    /// The transform of the last frame drawn.
    pub fn transform(&self) -> Option<FieldTransform> {
        self.transform
    }

    /// The heatmap on show: robot index and the map.
    pub fn heatmap(&self) -> Option<(usize, &pb::Costmap)> {
        self.heatmap.as_ref().map(|h| (h.robot, &h.map))
    }

    /// Shows a cost map that arrived for `robot`.
    pub fn set_heatmap(&mut self, ctx: &egui::Context, robot: usize, map: pb::Costmap) {
        let side = map.side as usize;
        if side == 0 || map.costs.len() != side * side {
            self.heatmap_error = Some(format!("the robot sent {} costs for {side} x {side} cells", map.costs.len()));
            return;
        }
        // Coloured by rank, not value: the basin is a few centimetres across and the rest of the
        // window is uniformly bad, so a value scale shows one dot; ranks show every valley.
        let mut order: Vec<usize> = (0..map.costs.len()).collect();
        order.sort_by(|&a, &b| map.costs[a].total_cmp(&map.costs[b]));
        let n = order.len().max(2) - 1;
        let mut img = ColorImage::filled([side, side], Color32::TRANSPARENT);
        for (rank, &k) in order.iter().enumerate() {
            let (i, j) = (k % side, k / side);
            // Rows go up the field from the lowest y; image rows go down the screen.
            img.pixels[(side - 1 - j) * side + i] = cost_colour(rank as f32 / n as f32).gamma_multiply(0.7);
        }
        let quantile = |q: f64| map.costs[order[((order.len() - 1) as f64 * q) as usize]];
        let range = [quantile(0.0), quantile(0.1), quantile(0.5), quantile(1.0)];
        let texture = ctx.load_texture("cost-heatmap", img, TextureOptions::NEAREST);
        self.heatmap = Some(Heatmap { robot, map, texture, range });
        self.heatmap_error = None;
    }

    /// Drops the heatmap (the robot left, or the user turned it off).
    pub fn clear_heatmap(&mut self) {
        self.heatmap = None;
    }

    /// Draws the field and every robot; returns what the user did.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        field: Option<&FieldModel>,
        robots: &[RobotOnField<'_>],
        selected: usize,
    ) -> Option<FieldAction> {
        let (area, resp) = ui.allocate_exact_size(ui.available_size(), egui::Sense::click_and_drag());
        let painter = ui.painter_at(area);
        painter.rect_filled(area, 0.0, Color32::from_gray(28));
        let Some(field) = field else {
            painter.text(
                area.center(),
                egui::Align2::CENTER_CENTER,
                "waiting for the robot's field (is localisation enabled?)",
                egui::FontId::proportional(16.0),
                Color32::GRAY,
            );
            self.drawn.clear();
            return None;
        };
        let board = field.board_cm;
        let fit = (area.width() / (board[0] as f32 * 1.08)).min(area.height() / (board[1] as f32 * 1.08));
        let mut t = FieldTransform { centre: area.center() + self.pan, scale: fit * self.zoom };
        let mut action = self.interact(ui, &resp, area, &mut t, fit, robots);
        self.transform = Some(t);
        self.pointer_cm = resp.hover_pos().map(|p| t.to_field(p));

        draw_board(&painter, field, &t, self.show.grid);
        if self.show.heatmap
            && let Some(h) = &self.heatmap
            && h.robot == selected
        {
            let m = &h.map;
            let half = f64::from(m.window_cm) + f64::from(m.step_cm) / 2.0;
            let (cx, cy) = (f64::from(m.centre_x_cm), f64::from(m.centre_y_cm));
            let rect = Rect::from_two_pos(t.to_screen([cx - half, cy + half]), t.to_screen([cx + half, cy - half]));
            painter.image(h.texture.id(), rect, Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0)), Color32::WHITE);
            painter.circle_stroke(
                t.to_screen([f64::from(m.min_x_cm), f64::from(m.min_y_cm)]),
                4.0,
                Stroke::new(1.5, Color32::WHITE),
            );
        }
        draw_lines(&painter, field, &t);

        self.drawn.clear();
        let mut sightings = Vec::new();
        for r in robots {
            let evidence = if r.index == selected {
                self.inspect.and_then(|n| r.track.evidence(n)).or_else(|| r.track.latest())
            } else {
                r.track.latest()
            };
            let Some(e) = evidence else { continue };
            if r.index == selected {
                self.draw_evidence(&painter, field, &t, e);
            }
            if self.show.trails {
                let trail: Vec<Pos2> = r.track.trail(self.trail_s).iter().map(|p| t.to_screen([p.x, p.y])).collect();
                let colour = if r.connected { r.colour.gamma_multiply(0.6) } else { Color32::from_gray(90) };
                painter.add(Shape::line(trail, Stroke::new(1.5, colour)));
            }
            if let Some((ball, d)) = e.ball {
                sightings.push((r.index, ball, d));
            }
            let dragged = self.drag.as_ref().filter(|d| d.robot == r.index).map(|d| d.pose);
            if let Some(pose) = dragged.or_else(|| e.pose()) {
                self.draw_robot(&painter, &t, r, e, pose, r.index == selected, dragged.is_some());
                self.drawn.push(DrawnRobot {
                    index: r.index,
                    frame_number: e.frame_number,
                    pose,
                    screen: t.to_screen([pose.x, pose.y]),
                });
            }
        }
        self.fused_ball = fuse_ball(&sightings);
        if let Some((ball, who)) = &self.fused_ball {
            let p = t.to_screen(*ball);
            let r = (2.1 * t.scale).max(4.0);
            painter.circle_filled(p, r, Color32::from_rgb(255, 130, 20));
            painter.circle_stroke(p, r, Stroke::new(1.0, Color32::BLACK));
            if who.len() > 1 {
                painter.text(
                    p + vec2(r + 2.0, -r),
                    egui::Align2::LEFT_BOTTOM,
                    format!("ball: {} robots", who.len()),
                    egui::FontId::proportional(11.0),
                    Color32::WHITE,
                );
            }
        }
        if let Some(p) = self.pointer_cm
            && let Some(q) = resp.hover_pos()
        {
            let cross = Stroke::new(1.0, Color32::from_white_alpha(90));
            painter.line_segment([pos2(area.left(), q.y), pos2(area.right(), q.y)], cross);
            painter.line_segment([pos2(q.x, area.top()), pos2(q.x, area.bottom())], cross);
            painter.text(
                q + vec2(8.0, 8.0),
                egui::Align2::LEFT_TOP,
                format!("({:.1}, {:.1}) cm", p[0], p[1]),
                egui::FontId::monospace(12.0),
                Color32::WHITE,
            );
        }
        if action.is_none()
            && resp.clicked()
            && let Some(q) = resp.interact_pointer_pos()
            && let Some(hit) = self.robot_at(q, t.scale)
            && hit != selected
        {
            action = Some(FieldAction::Select(hit));
        }
        action
    }

    /// Zoom, pan and robot dragging; returns a placement when a drag ends.
    fn interact(
        &mut self,
        ui: &egui::Ui,
        resp: &egui::Response,
        area: Rect,
        t: &mut FieldTransform,
        fit: f32,
        robots: &[RobotOnField<'_>],
    ) -> Option<FieldAction> {
        if resp.double_clicked() {
            self.zoom = 1.0;
            self.pan = Vec2::ZERO;
        }
        let scroll = ui.input(|i| i.smooth_scroll_delta.y);
        if resp.drag_started_by(egui::PointerButton::Primary)
            && let Some(q) = resp.interact_pointer_pos()
            && let Some(hit) = self.robot_at(q, t.scale)
            && let Some(r) = robots.iter().find(|r| r.index == hit && r.connected && r.can_control)
            && let Some(d) = self.drawn.iter().find(|d| d.index == r.index)
        {
            self.drag = Some(Drag { robot: hit, pose: d.pose });
        }
        if let Some(drag) = &mut self.drag {
            if let Some(q) = resp.interact_pointer_pos() {
                let [x, y] = t.to_field(q);
                drag.pose.x = x;
                drag.pose.y = y;
            }
            // Scrolling while dragging turns the robot instead of zooming.
            drag.pose.heading_deg =
                (drag.pose.heading_deg + f64::from(scroll) / 10.0 + 180.0).rem_euclid(360.0) - 180.0;
            if resp.drag_stopped() || !resp.dragged() {
                let Drag { robot, pose } = self.drag.take()?;
                return Some(FieldAction::Place { robot, pose });
            }
            return None;
        }
        if resp.dragged_by(egui::PointerButton::Secondary)
            || resp.dragged_by(egui::PointerButton::Middle)
            || resp.dragged_by(egui::PointerButton::Primary)
        {
            self.pan += resp.drag_delta();
        }
        if let Some(p) = resp.hover_pos()
            && scroll != 0.0
        {
            let old = self.zoom;
            self.zoom = (self.zoom * (scroll / 200.0).exp()).clamp(0.5, 20.0);
            let c = area.center() + self.pan;
            self.pan += (p - c) * (1.0 - self.zoom / old);
        }
        *t = FieldTransform { centre: area.center() + self.pan, scale: fit * self.zoom };
        None
    }

    /// The robot drawn under a screen point.
    fn robot_at(&self, q: Pos2, scale: f32) -> Option<usize> {
        let reach = (ROBOT_RADIUS_CM as f32 * scale).max(10.0);
        self.drawn
            .iter()
            .filter(|d| d.screen.distance(q) <= reach)
            .min_by(|a, b| a.screen.distance(q).total_cmp(&b.screen.distance(q)))
            .map(|d| d.index)
    }

    #[allow(clippy::too_many_arguments)]
    fn draw_robot(
        &self,
        painter: &egui::Painter,
        t: &FieldTransform,
        r: &RobotOnField<'_>,
        e: &Evidence,
        pose: FieldPose,
        selected: bool,
        dragging: bool,
    ) {
        let l = &e.localisation;
        let c = t.to_screen([pose.x, pose.y]);
        let colour = if r.connected { r.colour } else { Color32::from_gray(110) };
        // The filter's uncertainty: 1 and 2 sigma.
        if l.sigma_x_cm > 0.0 && l.sigma_y_cm > 0.0 && !dragging {
            let (axes, angle) = ellipse(f64::from(l.sigma_x_cm), f64::from(l.sigma_y_cm), f64::from(l.cov_xy_cm2));
            for (k, alpha) in [(1.0, 200), (2.0, 110)] {
                let pts: Vec<Pos2> = (0..48)
                    .map(|i| {
                        let a = f64::from(i) / 48.0 * std::f64::consts::TAU;
                        let (u, v) = (k * axes[0] * a.cos(), k * axes[1] * a.sin());
                        let (s, cs) = angle.sin_cos();
                        t.to_screen([pose.x + cs * u - s * v, pose.y + s * u + cs * v])
                    })
                    .collect();
                painter.add(Shape::closed_line(pts, Stroke::new(1.2, colour.gamma_multiply(alpha as f32 / 255.0))));
            }
        }
        let radius = (ROBOT_RADIUS_CM as f32 * t.scale).max(6.0);
        let status = match e.status() {
            _ if !r.connected => Color32::from_gray(110),
            pb::LocaliserStatus::Tracking => Color32::from_rgb(90, 220, 120),
            pb::LocaliserStatus::Relocalised => Color32::from_rgb(255, 190, 60),
            _ => Color32::from_rgb(255, 90, 80),
        };
        painter.circle_filled(c, radius, colour.gamma_multiply(if dragging { 0.4 } else { 0.75 }));
        painter.circle_stroke(c, radius, Stroke::new(if selected { 3.0 } else { 2.0 }, status));
        let (s, cs) = pose.heading_deg.to_radians().sin_cos();
        let tip = t.to_screen([pose.x + cs * ROBOT_RADIUS_CM * 1.6, pose.y + s * ROBOT_RADIUS_CM * 1.6]);
        painter.arrow(c, tip - c, Stroke::new(2.0, Color32::WHITE));
        painter.text(
            c + vec2(radius + 3.0, -radius - 3.0),
            egui::Align2::LEFT_BOTTOM,
            r.name,
            egui::FontId::proportional(12.0),
            if r.connected { Color32::WHITE } else { Color32::from_gray(140) },
        );
    }

    fn draw_evidence(&self, painter: &egui::Painter, field: &FieldModel, t: &FieldTransform, e: &Evidence) {
        let l = &e.localisation;
        if e.status() == pb::LocaliserStatus::Lost {
            for c in &l.candidates {
                draw_candidate(painter, t, c);
            }
        }
        let pose = e.pose().or_else(|| l.fix.as_ref().map(FieldPose::of));
        if self.show.estimate
            && let Some(est) = &l.estimate
        {
            let p = t.to_screen([f64::from(est.x_cm), f64::from(est.y_cm)]);
            let k = 5.0;
            let s = Stroke::new(1.5, Color32::from_rgb(120, 200, 255));
            painter.line_segment([p - vec2(k, k), p + vec2(k, k)], s);
            painter.line_segment([p - vec2(k, -k), p + vec2(k, -k)], s);
            painter.circle_stroke(
                p,
                l.bound_cm * t.scale,
                Stroke::new(1.0, Color32::from_rgba_unmultiplied(120, 200, 255, 110)),
            );
        }
        if self.show.goal_lines
            && let Some(g) = &l.goal_pose
        {
            // The goals' own answer: far from the fix means a goal is misread (or the fix is
            // the field's twin).
            let p = t.to_screen([f64::from(g.x_cm), f64::from(g.y_cm)]);
            let gold = Color32::from_rgb(255, 215, 80);
            let k = 6.0;
            let diamond = vec![p + vec2(0.0, -k), p + vec2(k, 0.0), p + vec2(0.0, k), p + vec2(-k, 0.0)];
            painter.add(Shape::closed_line(diamond, Stroke::new(1.5, gold)));
            let (s, c) = f64::from(g.heading_deg).to_radians().sin_cos();
            let tip = t.to_screen([f64::from(g.x_cm) + c * 15.0, f64::from(g.y_cm) + s * 15.0]);
            painter.line_segment([p, tip], Stroke::new(1.5, gold));
        }
        if self.show.path && l.path.len() > 1 {
            let pts: Vec<Pos2> = l.path.iter().map(|p| t.to_screen([f64::from(p.x_cm), f64::from(p.y_cm)])).collect();
            for p in &pts {
                painter.circle_filled(*p, 2.0, Color32::from_rgb(230, 120, 255));
            }
            painter.add(Shape::line(pts, Stroke::new(1.2, Color32::from_rgb(230, 120, 255))));
        }
        let Some(pose) = pose else { return };
        let c = t.to_screen([pose.x, pose.y]);
        if self.show.rays {
            for ray in &l.rays {
                let a = pose.heading_deg.to_radians() + f64::from(ray.bearing_deg).to_radians();
                let at = |d: f32| t.to_screen([pose.x + a.cos() * f64::from(d), pose.y + a.sin() * f64::from(d)]);
                painter.line_segment([c, at(ray.expected_cm)], Stroke::new(1.0, Color32::from_white_alpha(40)));
                let colour =
                    if ray.suspicious { Color32::from_rgb(255, 70, 60) } else { Color32::from_rgb(150, 230, 255) };
                painter.line_segment([c, at(ray.observed_cm)], Stroke::new(1.0, colour.gamma_multiply(0.8)));
            }
        }
        if self.show.obstacles {
            for o in &l.obstacles {
                // The 2020 view: a triangle over the suspicious rays, and a circle of the robot.
                let a = pose.heading_deg.to_radians() + f64::from(o.bearing_deg).to_radians();
                let half = (f64::from(o.width_cm) / 2.0 / f64::from(o.distance_cm).max(1.0)).atan();
                let d = f64::from(o.distance_cm);
                let corner = |da: f64| t.to_screen([pose.x + (a + da).cos() * d, pose.y + (a + da).sin() * d]);
                let tri = vec![c, corner(-half), corner(half)];
                painter.add(Shape::convex_polygon(
                    tri,
                    Color32::from_rgba_unmultiplied(255, 70, 60, 50),
                    Stroke::new(1.0, Color32::from_rgb(255, 70, 60)),
                ));
                let centre = t.to_screen([f64::from(o.field_x_cm), f64::from(o.field_y_cm)]);
                painter.circle_stroke(
                    centre,
                    (ROBOT_RADIUS_CM as f32 * t.scale).max(5.0),
                    Stroke::new(1.5, Color32::from_rgb(255, 70, 60)),
                );
            }
        }
        if self.show.goal_lines {
            for (goal, g) in &e.goals {
                let goal_colour = match goal {
                    GoalColour::Blue => Color32::from_rgb(80, 140, 255),
                    GoalColour::Yellow => Color32::from_rgb(250, 220, 60),
                };
                painter.line_segment([c, t.to_screen(*g)], Stroke::new(1.0, goal_colour.gamma_multiply(0.7)));
            }
        }
        if self.show.line_points {
            for p in l.line_points_cm.chunks_exact(2) {
                let q = pose.field_from_robot([f64::from(p[0]), f64::from(p[1])]);
                let residual = field.nearest_line(q).0;
                let s = t.to_screen(q);
                let col = residual_colour(residual);
                if residual <= INLIER_CM {
                    painter.circle_filled(s, 2.5, col);
                } else {
                    painter.circle_stroke(s, 3.0, Stroke::new(1.2, col));
                }
            }
        }
    }

    /// The field view's controls, legend and plots for the selected robot (the side panel);
    /// returns an action.
    pub fn controls_ui(&mut self, ui: &mut egui::Ui, robot: Option<&RobotOnField<'_>>) -> Option<FieldAction> {
        let mut action = None;
        ui.label(RichText::new("Field").strong());
        ui.horizontal_wrapped(|ui| {
            ui.checkbox(&mut self.show.line_points, "line points");
            ui.checkbox(&mut self.show.rays, "rays");
            ui.checkbox(&mut self.show.estimate, "prediction + bound");
            ui.checkbox(&mut self.show.path, "optimiser path");
            ui.checkbox(&mut self.show.obstacles, "obstacles");
            ui.checkbox(&mut self.show.goal_lines, "goal lines");
            ui.checkbox(&mut self.show.trails, "trails");
            ui.checkbox(&mut self.show.heatmap, "cost heatmap");
            ui.checkbox(&mut self.show.grid, "10 cm grid");
        });
        ui.add(egui::Slider::new(&mut self.trail_s, 1.0..=30.0).text("trail s"));
        residual_legend(ui);
        if let Some(h) = &self.heatmap
            && self.show.heatmap
        {
            cost_legend(ui, h.range, &h.map);
        }
        if let Some(e) = &self.heatmap_error {
            ui.label(RichText::new(e).color(Color32::from_rgb(255, 110, 90)));
        }
        let Some(r) = robot else { return action };
        ui.separator();
        ui.horizontal(|ui| {
            if ui
                .add_enabled(r.connected, egui::Button::new("Cost heatmap"))
                .on_hover_text("The localiser's cost over ±50 cm at 1 cm around the pose, at its heading")
                .clicked()
            {
                action = Some(FieldAction::Heatmap);
            }
            if ui
                .add_enabled(r.connected && r.can_control, egui::Button::new("Relocalise now"))
                .on_hover_text("Drop the pose and search the whole field on the next frame")
                .clicked()
            {
                action = Some(FieldAction::Relocalise);
            }
        });
        if !r.can_control {
            ui.label(RichText::new("Watch only: placing and relocalising need the token.").weak().small());
        } else {
            ui.label(RichText::new("Drag a robot to place it; scroll while dragging to turn it.").weak().small());
        }
        match self.inspect.and_then(|n| r.track.evidence(n)) {
            Some(e) => {
                ui.horizontal(|ui| {
                    ui.label(RichText::new(format!("showing frame {}", e.frame_number)).strong());
                    if ui.button("Back to live").clicked() {
                        self.inspect = None;
                    }
                });
            }
            None => self.inspect = None,
        }
        if let Some(e) = self.inspect.and_then(|n| r.track.evidence(n)).or_else(|| r.track.latest()) {
            evidence_summary(ui, e);
        }
        ui.separator();
        if let Some(n) = plots_ui(ui, r.track) {
            self.inspect = Some(n);
        }
        action
    }
}

/// A pose a lost localiser considered: a grey robot with its heading and why it was refused.
fn draw_candidate(painter: &egui::Painter, t: &FieldTransform, c: &pb::Candidate) {
    let Some(p) = c.pose.as_ref().map(FieldPose::of) else { return };
    let centre = t.to_screen([p.x, p.y]);
    let grey = Color32::from_gray(150);
    let radius = (ROBOT_RADIUS_CM as f32 * t.scale).max(5.0);
    painter.circle_stroke(centre, radius, Stroke::new(1.5, grey));
    let (s, co) = p.heading_deg.to_radians().sin_cos();
    let tip = t.to_screen([p.x + co * ROBOT_RADIUS_CM * 1.6, p.y + s * ROBOT_RADIUS_CM * 1.6]);
    painter.line_segment([centre, tip], Stroke::new(1.5, grey));
    painter.text(
        centre + vec2(radius + 3.0, radius + 3.0),
        egui::Align2::LEFT_TOP,
        candidate_text(c),
        egui::FontId::proportional(11.0),
        grey,
    );
}

/// A candidate's figures and why it was not taken, for a person.
pub fn candidate_text(c: &pb::Candidate) -> String {
    let why = match pb::CandidateRefusal::try_from(c.refusal).unwrap_or(pb::CandidateRefusal::Unspecified) {
        pb::CandidateRefusal::FewOnLines => "too few points on lines",
        pb::CandidateRefusal::GoalsDisagree => "a goal is seen where the pose has none",
        pb::CandidateRefusal::Outranked => "another pose fitted better",
        pb::CandidateRefusal::Unspecified => "refused",
    };
    format!("{:.0} % on lines, cost {:.2}: {why}", 100.0 * c.share_on_lines, c.cost)
}

fn evidence_summary(ui: &mut egui::Ui, e: &Evidence) {
    let l = &e.localisation;
    let status = match e.status() {
        pb::LocaliserStatus::Tracking => "tracking",
        pb::LocaliserStatus::Lost => "lost",
        pb::LocaliserStatus::Relocalised => "relocalised",
        pb::LocaliserStatus::Unspecified => "-",
    };
    match e.pose() {
        Some(p) => ui.label(
            RichText::new(format!(
                "frame {}: {status} at ({:.1}, {:.1}) cm, {:.1}° ± ({:.1}, {:.1}) cm",
                e.frame_number, p.x, p.y, p.heading_deg, l.sigma_x_cm, l.sigma_y_cm
            ))
            .monospace(),
        ),
        None => ui.label(RichText::new(format!("frame {}: {status}", e.frame_number)).monospace()),
    };
    ui.label(
        RichText::new(format!(
            "{} · cost {:.3} · {}/{} inliers · {} it · solve {:.2} ms · {} {}",
            l.method,
            l.cost,
            l.inliers,
            l.points,
            l.iterations,
            f64::from(l.solve_us) / 1000.0,
            l.filter,
            l.update
        ))
        .monospace()
        .small(),
    );
    if e.status() == pb::LocaliserStatus::Lost && !l.candidates.is_empty() {
        ui.label(RichText::new("Lost. Poses considered (grey on the field):").small());
        for c in &l.candidates {
            let p = c.pose.as_ref().map(FieldPose::of).unwrap_or_default();
            let text = format!("({:.1}, {:.1}) cm, {:.0}°: {}", p.x, p.y, p.heading_deg, candidate_text(c));
            ui.label(RichText::new(text).monospace().small().color(Color32::from_gray(170)));
        }
    }
}

/// The selected robot's last 30 s; a click returns the frame under the pointer.
fn plots_ui(ui: &mut egui::Ui, track: &FieldTrack) -> Option<u64> {
    let figures = track.figures();
    let t0 = figures.front()?.time_s;
    let now = figures.back()?.time_s - t0;
    let series = |f: &dyn Fn(&crate::field_track::Figures) -> Option<f64>| -> Vec<[f64; 2]> {
        figures.iter().filter_map(|x| f(x).map(|v| [x.time_s - t0, v])).collect()
    };
    let mut clicked = None;
    let mut plot = |ui: &mut egui::Ui, id: &str, label: &str, lines: Vec<(&str, Vec<[f64; 2]>, Color32)>| {
        ui.label(RichText::new(label).small());
        Plot::new(id).height(70.0).show_axes([false, true]).allow_scroll(false).allow_drag(false).show(ui, |p| {
            for (name, pts, colour) in lines {
                p.line(Line::new(name, pts).color(colour));
            }
            p.vline(VLine::new("now", now).color(Color32::GRAY));
            if p.response().clicked()
                && let Some(at) = p.pointer_coordinate()
            {
                clicked = track.nearest_frame(at.x + t0);
            }
        });
    };
    plot(
        ui,
        "field cost",
        "cost per point",
        vec![("cost", series(&|f| Some(f.cost)), Color32::from_rgb(255, 190, 60))],
    );
    plot(
        ui,
        "field inliers",
        "inliers / points",
        vec![
            ("inliers", series(&|f| Some(f64::from(f.inliers))), Color32::from_rgb(90, 220, 120)),
            ("points", series(&|f| Some(f64::from(f.points))), Color32::GRAY),
        ],
    );
    plot(
        ui,
        "field solve",
        "solve ms",
        vec![("solve", series(&|f| Some(f.solve_ms)), Color32::from_rgb(120, 200, 255))],
    );
    plot(
        ui,
        "field jump",
        "jump per frame cm · odometry against vision cm",
        vec![
            ("jump", series(&|f| f.jump_cm), Color32::from_rgb(255, 90, 80)),
            ("prediction - fix", series(&|f| f.prediction_gap_cm), Color32::from_rgb(230, 120, 255)),
        ],
    );
    clicked
}

/// Carpet, walls, goals and the optional grid.
fn draw_board(painter: &egui::Painter, field: &FieldModel, t: &FieldTransform, grid: bool) {
    let [hx, hy] = field.half_board();
    let [r, g, b] = field.colours.grass;
    let board = Rect::from_two_pos(t.to_screen([-hx, hy]), t.to_screen([hx, -hy]));
    painter.rect_filled(board, 0.0, Color32::from_rgb(r, g, b).gamma_multiply(0.75));
    if let Some(w) = &field.walls {
        let [r, g, b] = w.rgb;
        painter.rect_stroke(board, 0.0, Stroke::new(3.0, Color32::from_rgb(r, g, b)), egui::StrokeKind::Outside);
    }
    if grid {
        let s = Stroke::new(0.5, Color32::from_white_alpha(28));
        let mut x = (-hx / 10.0).ceil() * 10.0;
        while x <= hx {
            painter.line_segment([t.to_screen([x, -hy]), t.to_screen([x, hy])], s);
            x += 10.0;
        }
        let mut y = (-hy / 10.0).ceil() * 10.0;
        while y <= hy {
            painter.line_segment([t.to_screen([-hx, y]), t.to_screen([hx, y])], s);
            y += 10.0;
        }
    }
    for goal in &field.goals {
        let [r, g, b] = goal.inside_rgb;
        let out = goal.outward();
        let (x0, x1) = (goal.mouth_x_cm, goal.mouth_x_cm + out * goal.depth_cm);
        let w = goal.width_cm / 2.0;
        let rect = Rect::from_two_pos(t.to_screen([x0, w]), t.to_screen([x1, -w]));
        painter.rect_filled(rect, 0.0, Color32::from_rgb(r, g, b));
    }
}

/// The painted lines (over the heatmap, so its valleys can be read against them).
fn draw_lines(painter: &egui::Painter, field: &FieldModel, t: &FieldTransform) {
    let [r, g, b] = field.colours.line;
    let line =
        Stroke::new((field.line_width_cm as f32 * t.scale).max(1.0), Color32::from_rgb(r, g, b).gamma_multiply(0.85));
    for p in field.primitives() {
        match p {
            Primitive::Segment { a, b } => {
                painter.line_segment([t.to_screen(a), t.to_screen(b)], line);
            }
            Primitive::Arc { c, r, start, sweep } => {
                let n = ((sweep * r / 3.0).ceil() as usize).clamp(8, 128);
                let pts: Vec<Pos2> = (0..=n)
                    .map(|i| {
                        let a = start + sweep * i as f64 / n as f64;
                        t.to_screen([c[0] + r * a.cos(), c[1] + r * a.sin()])
                    })
                    .collect();
                painter.add(Shape::line(pts, line));
            }
            Primitive::Point { c, radius } => {
                painter.circle_filled(t.to_screen(c), (radius as f32 * t.scale).max(1.5), line.color);
            }
        }
    }
}

/// Green on a line, yellow at the inlier distance, red beyond.
fn residual_colour(d: f64) -> Color32 {
    let u = (d / RESIDUAL_SCALE_CM).clamp(0.0, 1.0) as f32;
    let lerp = |a: u8, b: u8, t: f32| (f32::from(a) + (f32::from(b) - f32::from(a)) * t) as u8;
    let split = (INLIER_CM / RESIDUAL_SCALE_CM) as f32;
    if u <= split {
        let t = u / split;
        Color32::from_rgb(lerp(60, 255, t), lerp(230, 230, t), lerp(90, 40, t))
    } else {
        let t = (u - split) / (1.0 - split);
        Color32::from_rgb(255, lerp(230, 50, t), lerp(40, 40, t))
    }
}

/// Dark blue at 0 (the lowest cost) to yellow at 1 (the highest).
fn cost_colour(t: f32) -> Color32 {
    let stops = [(20, 10, 80), (60, 40, 170), (30, 150, 200), (120, 210, 90), (250, 230, 50)];
    let x = t.clamp(0.0, 1.0) * (stops.len() - 1) as f32;
    let i = (x.floor() as usize).min(stops.len() - 2);
    let f = x - i as f32;
    let mix = |a: u8, b: u8| (f32::from(a) + (f32::from(b) - f32::from(a)) * f) as u8;
    let (a, b) = (stops[i], stops[i + 1]);
    Color32::from_rgb(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// A legend's colour scale: `colour(t)` for t from 0 to 1, left to right.
fn colour_bar(ui: &mut egui::Ui, colour: impl Fn(f32) -> Color32) {
    const STEPS: usize = 60;
    let (rect, _) = ui.allocate_exact_size(vec2(120.0, 10.0), egui::Sense::hover());
    let w = rect.width() / STEPS as f32;
    for k in 0..STEPS {
        let x0 = rect.left() + w * k as f32;
        let r = Rect::from_min_max(pos2(x0, rect.top()), pos2(x0 + w + 0.5, rect.bottom()));
        ui.painter().rect_filled(r, 0.0, colour(k as f32 / (STEPS - 1) as f32));
    }
}

fn residual_legend(ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        ui.label(RichText::new("residual").small());
        colour_bar(ui, |t| residual_colour(RESIDUAL_SCALE_CM * f64::from(t)));
        ui.label(
            RichText::new(format!("0 · {INLIER_CM:.0} (inlier) · {RESIDUAL_SCALE_CM:.0}+ cm; hollow: outlier")).small(),
        );
    });
}

fn cost_legend(ui: &mut egui::Ui, range: [f32; 4], map: &pb::Costmap) {
    ui.horizontal(|ui| {
        ui.label(RichText::new("cost").small());
        colour_bar(ui, cost_colour);
        ui.label(
            RichText::new(format!(
                "by rank: min {:.2} · 10% {:.2} · median {:.1} · max {:.1}",
                range[0], range[1], range[2], range[3]
            ))
            .small(),
        );
    });
    ui.label(
        RichText::new(format!(
            "frame {}: ±{:.0} cm at {:.1} cm, {:.1}°; minimum ({:.1}, {:.1}) cm; {:.1} ms on the robot",
            map.frame_number,
            map.window_cm,
            map.step_cm,
            map.heading_deg,
            map.min_x_cm,
            map.min_y_cm,
            f64::from(map.time_us) / 1000.0
        ))
        .small(),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_transform_round_trips_and_puts_plus_y_up() {
        let t = FieldTransform { centre: pos2(100.0, 50.0), scale: 2.0 };
        let q = t.to_screen([10.0, 5.0]);
        assert_eq!(q, pos2(120.0, 40.0));
        let back = t.to_field(q);
        assert!((back[0] - 10.0).abs() < 1e-6 && (back[1] - 5.0).abs() < 1e-6);
    }

    #[test]
    fn colour_scales_run_from_good_to_bad() {
        // Residuals: from green to red, every step at least as red (red minus green) as the one
        // before, and flat beyond the scale.
        let redness = |c: Color32| i32::from(c.r()) - i32::from(c.g());
        let residuals: Vec<i32> = (0..=200).map(|k| redness(residual_colour(f64::from(k) * 0.5))).collect();
        assert!(residuals.windows(2).all(|w| w[0] <= w[1]), "{residuals:?}");
        assert!(residuals[0] < -100 && *residuals.last().expect("steps") > 100, "green to red: {residuals:?}");
        assert_eq!(residual_colour(RESIDUAL_SCALE_CM * 3.0), residual_colour(RESIDUAL_SCALE_CM));
        assert!(redness(residual_colour(INLIER_CM * 0.5)) < redness(residual_colour(INLIER_CM * 2.0)));
        // Cost: dark to bright (BT.601 luma), every step at least as bright as the one before.
        let luma = |c: Color32| 0.299 * f32::from(c.r()) + 0.587 * f32::from(c.g()) + 0.114 * f32::from(c.b());
        let costs: Vec<f32> = (0..=100).map(|k| luma(cost_colour(k as f32 / 100.0))).collect();
        // (Within the one level each channel loses to rounding.)
        assert!(costs.windows(2).all(|w| w[0] <= w[1] + 1.0), "{costs:?}");
        assert!(costs[0] < 40.0 && costs[100] > 180.0, "dark to bright: {costs:?}");
        assert_eq!(cost_colour(-1.0), cost_colour(0.0));
        assert_eq!(cost_colour(2.0), cost_colour(1.0));
    }
}
