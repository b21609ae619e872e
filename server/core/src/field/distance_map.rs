//! Distance from any field point to the nearest line centre, with its gradient: what the
//! localiser's objective is built on.
//!
//! Values are exact at grid nodes (each node's distance is computed to the line primitives
//! themselves, not to a rasterised image of them) and bilinear between nodes. Each primitive only
//! visits the nodes within `cap_cm` of its bounding box, so building costs milliseconds (the 2020
//! system needed 30 s for its objective cache).

use super::FieldModel;

/// Distance and gradient at a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DistanceSample {
    /// Distance to the nearest line centre in cm (at most the map's cap).
    pub distance_cm: f64,
    /// Gradient of the distance with respect to field x and y (unit length away from lines,
    /// zero beyond the cap).
    pub gradient: [f64; 2],
}

/// A field's line-distance map on a regular grid.
#[derive(Debug, Clone)]
pub struct DistanceMap {
    origin: [f64; 2],
    resolution_cm: f64,
    nodes: [usize; 2],
    cap_cm: f64,
    /// Per node: distance, d/dx, d/dy.
    values: Vec<[f32; 3]>,
}

impl DistanceMap {
    /// Builds the map over the field's board at `resolution_cm` (default use: 1 cm), capping
    /// distances at `cap_cm`.
    pub fn build(field: &FieldModel, resolution_cm: f64, cap_cm: f64) -> Self {
        let res = resolution_cm.max(0.05);
        let [hx, hy] = field.half_board();
        // Nodes on a lattice through the field centre, covering the whole board.
        let origin = [(-hx / res).floor() * res, (-hy / res).floor() * res];
        let nodes = [((hx - origin[0]) / res).ceil() as usize + 1, ((hy - origin[1]) / res).ceil() as usize + 1];
        let mut values = vec![[cap_cm as f32, 0.0, 0.0]; nodes[0] * nodes[1]];
        for prim in field.primitives() {
            let b = prim.bounds();
            let lo = |v: f64, o: f64| (((v - cap_cm - o) / res).floor().max(0.0)) as usize;
            let hi = |v: f64, o: f64, n: usize| ((((v + cap_cm - o) / res).ceil()).max(0.0) as usize).min(n - 1);
            let (i0, i1) = (lo(b[0], origin[0]), hi(b[2], origin[0], nodes[0]));
            let (j0, j1) = (lo(b[1], origin[1]), hi(b[3], origin[1], nodes[1]));
            for j in j0..=j1 {
                let y = origin[1] + j as f64 * res;
                let row = &mut values[j * nodes[0]..(j + 1) * nodes[0]];
                for (i, v) in row.iter_mut().enumerate().take(i1 + 1).skip(i0) {
                    let x = origin[0] + i as f64 * res;
                    let (d, q) = prim.nearest([x, y]);
                    if (d as f32) < v[0] {
                        let g = if d > 1e-12 { [(x - q[0]) / d, (y - q[1]) / d] } else { [0.0, 0.0] };
                        *v = [d as f32, g[0] as f32, g[1] as f32];
                    }
                }
            }
        }
        DistanceMap { origin, resolution_cm: res, nodes, cap_cm, values }
    }

    /// Grid spacing in cm.
    pub fn resolution_cm(&self) -> f64 {
        self.resolution_cm
    }

    /// Distances are capped at this value.
    pub fn cap_cm(&self) -> f64 {
        self.cap_cm
    }

    /// Number of grid nodes along x and y.
    pub fn nodes(&self) -> [usize; 2] {
        self.nodes
    }

    /// The field position of node (0, 0), cm.
    pub fn origin(&self) -> [f64; 2] {
        self.origin
    }

    /// The distance stored at node `(i, j)` (`i` along x), cm; `None` off the grid.
    pub fn node_distance(&self, i: usize, j: usize) -> Option<f64> {
        (i < self.nodes[0] && j < self.nodes[1]).then(|| f64::from(self.values[j * self.nodes[0] + i][0]))
    }

    /// [`DistanceMap::sample`]'s distance alone, the same bits, without the gradient: what a cost
    /// (the solver's, the global search's, the cost map's) reads at every point.
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        let (c, [i, j], [tx, ty]) = self.cell(p);
        let n = self.nodes[0];
        let (v00, v10) = (self.values[j * n + i][0], self.values[j * n + i + 1][0]);
        let (v01, v11) = (self.values[(j + 1) * n + i][0], self.values[(j + 1) * n + i + 1][0]);
        let a = f64::from(v00) * (1.0 - tx) + f64::from(v10) * tx;
        let b = f64::from(v01) * (1.0 - tx) + f64::from(v11) * tx;
        // On the board (nearly every lookup) the clamp leaves the point where it was: skip the
        // hypot, whose value there is exactly 0.
        let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
        let beyond = if dx == 0.0 && dy == 0.0 { 0.0 } else { dx.hypot(dy) };
        a * (1.0 - ty) + b * ty + beyond
    }

    /// The point clamped to the grid, the node below and left of it, and where in that cell it is.
    fn cell(&self, p: [f64; 2]) -> ([f64; 2], [usize; 2], [f64; 2]) {
        let res = self.resolution_cm;
        let max =
            [self.origin[0] + (self.nodes[0] - 1) as f64 * res, self.origin[1] + (self.nodes[1] - 1) as f64 * res];
        let c = [p[0].clamp(self.origin[0], max[0]), p[1].clamp(self.origin[1], max[1])];
        let fx = (c[0] - self.origin[0]) / res;
        let fy = (c[1] - self.origin[1]) / res;
        // The clamp makes both at least 0, where truncating is the floor (and, unlike `floor`,
        // needs no libm call on baseline x86-64).
        let i = (fx as usize).min(self.nodes[0].saturating_sub(2));
        let j = (fy as usize).min(self.nodes[1].saturating_sub(2));
        (c, [i, j], [fx - i as f64, fy - j as f64])
    }

    /// Bilinear distance and gradient at a field point; beyond the board the distance grows by
    /// the distance to the board (so the localiser is pushed back onto the field).
    pub fn sample(&self, p: [f64; 2]) -> DistanceSample {
        let (c, [i, j], [tx, ty]) = self.cell(p);
        let n = self.nodes[0];
        let v00 = self.values[j * n + i];
        let v10 = self.values[j * n + i + 1];
        let v01 = self.values[(j + 1) * n + i];
        let v11 = self.values[(j + 1) * n + i + 1];
        let lerp = |k: usize| {
            let a = f64::from(v00[k]) * (1.0 - tx) + f64::from(v10[k]) * tx;
            let b = f64::from(v01[k]) * (1.0 - tx) + f64::from(v11[k]) * tx;
            a * (1.0 - ty) + b * ty
        };
        let (ox, oy) = (p[0] - c[0], p[1] - c[1]);
        let outside = ox.hypot(oy);
        let mut gradient = [lerp(1), lerp(2)];
        if outside > 0.0 {
            gradient = [ox / outside, oy / outside];
        }
        DistanceSample { distance_cm: lerp(0) + outside, gradient }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn map() -> (FieldModel, DistanceMap) {
        let f = FieldModel::preset("international").unwrap();
        let m = DistanceMap::build(&f, 1.0, 300.0);
        (f, m)
    }

    #[test]
    fn nodes_are_exact_and_gradients_point_away_from_lines() {
        let (f, m) = map();
        for p in [[0.0, 0.0], [96.0, 10.0], [-80.0, 30.0], [50.0, -60.0]] {
            let s = m.sample(p);
            assert!((s.distance_cm - f.nearest_line(p).0).abs() < 1e-4, "{p:?}");
        }
        // 10 cm inside the +x outer line, level with the field centre: gradient points to -x.
        let s = m.sample([86.5, 0.0]);
        assert!((s.distance_cm - 10.0).abs() < 1e-4 && (s.gradient[0] + 1.0).abs() < 1e-6, "{s:?}");
    }

    #[test]
    fn outside_the_board_distance_keeps_growing() {
        let (_, m) = map();
        let inside = m.sample([121.5, 0.0]).distance_cm;
        let out = m.sample([131.5, 0.0]);
        assert!((out.distance_cm - inside - 10.0).abs() < 1e-6 && out.gradient[0] > 0.99);
    }

    proptest! {
        #[test]
        fn bilinear_map_stays_within_half_a_cell_of_the_exact_distance(x in -121.0f64..121.0, y in -90.0f64..90.0) {
            let (f, m) = map();
            let exact = f.nearest_line([x, y]).0;
            // A distance function is 1-Lipschitz, so interpolating between nodes 1 cm apart can
            // be off by at most the distance to the nearest node.
            prop_assert!((m.sample([x, y]).distance_cm - exact).abs() <= 0.71, "{} vs {}", m.sample([x, y]).distance_cm, exact);
        }

        #[test]
        fn the_distance_alone_is_the_samples_to_the_bit(x in -200.0f64..200.0, y in -150.0f64..150.0) {
            let (_, m) = map();
            prop_assert_eq!(m.distance([x, y]).to_bits(), m.sample([x, y]).distance_cm.to_bits());
        }
    }
}
