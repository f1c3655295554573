//! The geometry the room layer's relit pass draws: the room's triangles a participant's
//! shadow can reach.
//!
//! The key light's shadow map is an orthographic view, so a caster darkens a surface point
//! only if the point lies behind it along the light, within the shadow filter's reach
//! across it. [`ShadowPrisms`] bounds that per changing caster on the CPU from its
//! vertices: the prism along the light over the convex hull of its silhouette (widened by
//! the filter's reach), behind its nearest depth. The relit pass draws only the room's
//! triangles that meet a prism ([`ShadowPrisms::select`]), whole, so each lands exactly on
//! the samples the layer holds. On a software rasterizer the relit pass costs what it
//! covers, and the room's triangles under four seated participants' shadows are a part of
//! the image, not a rectangle around all of them.

use glam::{Mat4, Vec2, Vec3, Vec4};
use vistel_scene::{Mesh, Vertex};

/// Rows of the light's view in which a caster's extreme points are kept for its hull.
const HULL_ROWS: usize = 512;

/// One caster's shadow volume in the light's normalised coordinates: the convex hull of
/// its vertices across the light, widened, as half-planes `w · c ≤ bound` (w's z zero),
/// and everything behind its nearest depth, lowered.
#[derive(Debug, Clone)]
struct Prism {
    planes: Vec<(Vec3, f32)>,
    /// The hull's bounds across the light (widened).
    lo: Vec2,
    hi: Vec2,
    /// The nearest depth it can shade from.
    cap: f32,
}

/// The changing casters' shadow volumes in the key light's view (see the module): per
/// caster, the prism over the convex hull of its silhouette, behind its nearest depth.
#[derive(Debug, Clone)]
pub struct ShadowPrisms {
    /// World → the light's normalised device coordinates (orthographic: affine).
    light: Mat4,
    /// Normalised units per metre across the light and along it (the map's axes are
    /// orthogonal and uniformly scaled; the depth axis has its own scale).
    across: f32,
    along: f32,
    prisms: Vec<Prism>,
}

/// The convex hull of points (Andrew's monotone chain), counter-clockwise, without
/// repeated or collinear points.
fn hull(mut p: Vec<Vec2>) -> Vec<Vec2> {
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let turn = |o: Vec2, a: Vec2, b: Vec2| (a - o).perp_dot(b - o);
    let mut h: Vec<Vec2> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = h.len();
        let points: Box<dyn Iterator<Item = &Vec2>> =
            if pass == 0 { Box::new(p.iter()) } else { Box::new(p.iter().rev()) };
        for &q in points {
            while h.len() >= start + 2 && turn(h[h.len() - 2], h[h.len() - 1], q) <= 0.0 {
                h.pop();
            }
            h.push(q);
        }
        // The last point of each chain starts the other.
        h.pop();
    }
    h
}

impl ShadowPrisms {
    /// No casters yet, in the light's view `light` (world → normalised device coordinates
    /// of an orthographic shadow map).
    pub fn new(light: Mat4) -> ShadowPrisms {
        let rows = light.transpose();
        let across = rows.x_axis.truncate().length().max(rows.y_axis.truncate().length());
        let along = rows.z_axis.truncate().length();
        ShadowPrisms { light, across, along, prisms: Vec::new() }
    }

    /// Adds a caster: its world-space vertices. Every point of its triangles lies within
    /// `longest / √3` (`longest`: metres, its longest edge) of one of their corners, and a
    /// receiver point is shaded by shadow-map texels within `margin` (metres, across the
    /// light) of it; both widen the hull and lower the depth.
    pub fn add(&mut self, vertices: impl IntoIterator<Item = Vec3>, longest: f32, margin: f32) {
        let grow = longest / 3f32.sqrt() + margin;
        let (reach, lower) = (grow * self.across, grow * self.along);
        // The hull of each row's leftmost and rightmost points (rows of the light's view): a
        // point between them lies within a row's height of their segment, so the hull
        // widened by that holds every point — and is made from about a thousand points, not
        // a participant's thousands of vertices.
        let mut nearest = f32::INFINITY;
        let mut rows: Vec<Option<(Vec2, Vec2)>> = vec![None; HULL_ROWS];
        // (Points above or below the view's rows are kept as they are.)
        let mut beyond = Vec::new();
        for p in vertices {
            let c = self.light.project_point3(p);
            if !c.is_finite() {
                continue;
            }
            nearest = nearest.min(c.z);
            let q = c.truncate();
            let r = ((q.y + 1.0) * 0.5 * HULL_ROWS as f32).floor();
            if !(0.0..HULL_ROWS as f32).contains(&r) {
                beyond.push(q);
                continue;
            }
            let row = rows[r as usize].get_or_insert((q, q));
            if q.x < row.0.x {
                row.0 = q;
            }
            if q.x > row.1.x {
                row.1 = q;
            }
        }
        let mut points: Vec<Vec2> = rows.into_iter().flatten().flat_map(|(a, b)| [a, b]).collect();
        points.extend(beyond);
        let reach = reach + 2.0 / HULL_ROWS as f32;
        let h = hull(points);
        if h.is_empty() {
            return;
        }
        let mut planes = Vec::with_capacity(h.len() + 4);
        for k in 0..h.len() {
            let (a, b) = (h[k], h[(k + 1) % h.len()]);
            let edge = b - a;
            if edge.length_squared() > 0.0 {
                // Outward of a counter-clockwise hull: the edge turned clockwise.
                let n = Vec2::new(edge.y, -edge.x).normalize();
                planes.push((n.extend(0.0), n.dot(a) + reach));
            }
        }
        let (lo, hi) = h.iter().fold((Vec2::INFINITY, Vec2::NEG_INFINITY), |(lo, hi), &q| (lo.min(q), hi.max(q)));
        let (lo, hi) = (lo - Vec2::splat(reach), hi + Vec2::splat(reach));
        // The hull's bounds too (one or two points make no edges; sharp corners reach less
        // far out than the widened bounds).
        planes.extend([(Vec3::NEG_X, -lo.x), (Vec3::X, hi.x), (Vec3::NEG_Y, -lo.y), (Vec3::Y, hi.y)]);
        let cap = nearest - lower;
        planes.push((Vec3::NEG_Z, -cap));
        self.prisms.push(Prism { planes, lo, hi, cap });
    }

    /// Whether no caster was added.
    pub fn is_empty(&self) -> bool {
        self.prisms.is_empty()
    }

    /// The triangles of `mesh` (placed by `model`) that meet a caster's shadow volume,
    /// appended to `out` whole, as a triangle list in model space.
    ///
    /// Whole, not cut to the volumes: a piece of a triangle is rasterized from other
    /// corners, so its samples' depths and coverage are not exactly its triangle's, and the
    /// relit pass must land on the samples the layer holds (cut pieces left a sample here
    /// and there unlit next to a participant's foot, and slivers seen edge-on failed the
    /// depth test). A multisampled pixel is shaded once, at its centre, even for a triangle
    /// that covers only some of its samples: so the volumes are widened, per triangle, by
    /// `pixel(world point, world normal)` — how far (metres) on the triangle's plane a
    /// pixel's centre can lie from its samples there — taken at its corners.
    pub fn select(&self, mesh: &Mesh, model: Mat4, pixel: impl Fn(Vec3, Vec3) -> f32, out: &mut Vec<Vertex>) {
        let to_light = self.light * model;
        for t in mesh.indices.chunks_exact(3) {
            let (Some(&a), Some(&b), Some(&c)) =
                (mesh.vertices.get(t[0] as usize), mesh.vertices.get(t[1] as usize), mesh.vertices.get(t[2] as usize))
            else {
                continue;
            };
            let tri = [a, b, c];
            let at = tri.map(|v| to_light.project_point3(Vec3::from(v.position)));
            let (lo, hi) = at.iter().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), c| (lo.min(*c), hi.max(*c)));
            if !(lo.is_finite() && hi.is_finite()) {
                continue;
            }
            let world = tri.map(|v| model.transform_point3(Vec3::from(v.position)));
            let normal = (world[1] - world[0]).cross(world[2] - world[0]).normalize_or_zero();
            let widen = world.iter().map(|&w| pixel(w, normal)).fold(0.0f32, f32::max);
            let (wide, deep) = (widen * self.across, widen * self.along);
            let meets = self.prisms.iter().any(|p| {
                // Beside the volume, or the whole triangle in front of its nearest depth.
                if hi.x < p.lo.x - wide || hi.y < p.lo.y - wide || lo.x > p.hi.x + wide || lo.y > p.hi.y + wide {
                    return false;
                }
                if hi.z < p.cap - deep {
                    return false;
                }
                // The volume widened: its sides across the light, its cap along it.
                let planes = p.planes.iter().map(|&(n, b)| (n, b + if n.z == 0.0 { wide } else { deep }));
                clip_polygon(at.to_vec(), planes).len() >= 3
            });
            if meets {
                out.extend(tri);
            }
        }
    }
}

/// One Sutherland–Hodgman step: the part of a convex polygon where `side` is at most zero
/// (`side` affine in the vertices, which `lerp` interpolates).
fn clip_by<T: Copy>(poly: Vec<T>, side: impl Fn(T) -> f32, lerp: impl Fn(T, T, f32) -> T) -> Vec<T> {
    if poly.iter().all(|&c| side(c) <= 0.0) {
        return poly;
    }
    let mut out = Vec::with_capacity(poly.len() + 2);
    for (k, &a) in poly.iter().enumerate() {
        let b = poly[(k + 1) % poly.len()];
        let (da, db) = (side(a), side(b));
        if da <= 0.0 {
            out.push(a);
        }
        if (da <= 0.0) != (db <= 0.0) {
            out.push(lerp(a, b, da / (da - db)));
        }
    }
    out
}

/// Clips a convex polygon (light coordinates) to half-spaces `w · c ≤ bound`.
fn clip_polygon(mut poly: Vec<Vec3>, planes: impl IntoIterator<Item = (Vec3, f32)>) -> Vec<Vec3> {
    for (n, bound) in planes {
        if poly.len() < 3 {
            return Vec::new();
        }
        poly = clip_by(poly, |c| n.dot(c) - bound, Vec3::lerp);
    }
    if poly.len() < 3 { Vec::new() } else { poly }
}

/// The area a triangle list covers in a `w × h` image of `view_proj` (pixels, before the
/// depth test): each triangle clipped to the view's frustum sides and near plane, back
/// faces left out unless `two_sided` — what the relit pass will rasterize.
pub fn screen_area(triangles: &[Vertex], model: Mat4, view_proj: Mat4, w: u32, h: u32, two_sided: bool) -> f64 {
    let m = view_proj * model;
    // In clip space: w > ε and |x|, |y| ≤ w, as half-spaces n · c ≤ 0.
    let planes = [
        Vec4::new(0.0, 0.0, 0.0, -1.0),
        Vec4::new(1.0, 0.0, 0.0, -1.0),
        Vec4::new(-1.0, 0.0, 0.0, -1.0),
        Vec4::new(0.0, 1.0, 0.0, -1.0),
        Vec4::new(0.0, -1.0, 0.0, -1.0),
    ];
    let mut sum = 0.0;
    for t in triangles.chunks_exact(3) {
        let mut poly: Vec<Vec4> = t.iter().map(|v| m * Vec3::from(v.position).extend(1.0)).collect();
        for (k, n) in planes.iter().enumerate() {
            // (The near plane a little in front of the eye.)
            let near = if k == 0 { 1e-5 } else { 0.0 };
            poly = clip_by(poly, |c| n.dot(c) + near, Vec4::lerp);
            if poly.len() < 3 {
                break;
            }
        }
        if poly.len() < 3 {
            continue;
        }
        // Signed area in normalised device coordinates (counter-clockwise: front).
        let p: Vec<Vec2> = poly.iter().map(|c| Vec2::new(c.x / c.w, c.y / c.w)).collect();
        let signed: f32 = (1..p.len() - 1).map(|k| 0.5 * (p[k] - p[0]).perp_dot(p[k + 1] - p[0])).sum();
        if signed > 0.0 || two_sided {
            sum += signed.abs() as f64 * 0.25 * w as f64 * h as f64;
        }
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;
    use vistel_scene::CameraPose;

    fn vertex(p: Vec3) -> Vertex {
        Vertex { position: p.to_array(), normal: [0.0, 1.0, 0.0], uv: [p.x, p.z], color: [1.0; 4] }
    }

    /// A point from a counter (a fixed low-discrepancy sequence in the unit cube).
    fn sample(k: u32) -> Vec3 {
        let f = |b: f32| (k as f32 * b).fract();
        Vec3::new(f(0.618_034), f(0.754_878), f(0.569_840))
    }

    fn light() -> (Mat4, Vec3) {
        let towards = Vec3::new(-0.45, 0.8, 0.4).normalize();
        let radius = 4.0;
        let pose = CameraPose::look_at(towards * radius * 2.0, Vec3::ZERO);
        (vistel_scene::orthographic(-radius, radius, -radius, radius, 0.01, radius * 4.0) * pose.view_matrix(), towards)
    }

    /// A 6 × 6 m floor of 10 cm squares (two triangles each), facing up.
    fn floor() -> Mesh {
        let n = 60;
        let mut m = Mesh::default();
        for j in 0..=n {
            for i in 0..=n {
                m.vertices.push(vertex(Vec3::new(-3.0 + 0.1 * i as f32, 0.0, 3.0 - 0.1 * j as f32)));
            }
        }
        for j in 0..n {
            for i in 0..n {
                let a = (j * (n + 1) + i) as u32;
                let (b, c, d) = (a + 1, a + 1 + (n + 1) as u32, a + (n + 1) as u32);
                m.indices.extend([a, b, c, a, c, d]);
            }
        }
        m
    }

    fn in_pieces(pieces: &[Vertex], q: Vec3) -> usize {
        pieces
            .chunks_exact(3)
            .filter(|t| {
                let p: Vec<Vec3> = t.iter().map(|v| Vec3::from(v.position)).collect();
                let s = |i: usize, j: usize| (p[j] - p[i]).cross(q - p[i]).y;
                let (x, y, z) = (s(0, 1), s(1, 2), s(2, 0));
                (x >= 0.0 && y >= 0.0 && z >= 0.0) || (x <= 0.0 && y <= 0.0 && z <= 0.0)
            })
            .count()
    }

    /// Every floor point a caster's shadow-map texels can reach (behind a caster point along
    /// the light, within the margin across it) lies in a selected triangle; they keep the
    /// floor's attributes and winding, and cover about the shadow's patch, not the floor.
    #[test]
    fn the_pieces_hold_every_point_a_caster_can_shade() {
        let (light, towards) = light();
        let (lo, hi) = (Vec3::new(-0.3, 0.4, -0.2), Vec3::new(0.1, 1.4, 0.3));
        // The caster: a box's surface as points (its "vertices"), 5 cm apart.
        let mut points = Vec::new();
        for k in 0..4000 {
            let s = sample(k);
            let mut p = lo + s * (hi - lo);
            // Onto the nearest face.
            let axis = (k % 3) as usize;
            p[axis] = if k % 2 == 0 { lo[axis] } else { hi[axis] };
            points.push(p);
        }
        let (longest, margin) = (0.05, 0.03);
        let mut columns = ShadowPrisms::new(light);
        assert!(columns.is_empty());
        columns.add(points.iter().copied(), longest, margin);
        assert!(!columns.is_empty());
        let mut pieces = Vec::new();
        columns.select(&floor(), Mat4::IDENTITY, |_, _| 0.0, &mut pieces);
        assert!(!pieces.is_empty() && pieces.len() % 3 == 0);
        let mut area = 0.0;
        for t in pieces.chunks_exact(3) {
            let p: Vec<Vec3> = t.iter().map(|v| Vec3::from(v.position)).collect();
            let n = (p[1] - p[0]).cross(p[2] - p[0]);
            area += 0.5 * n.length();
            assert!(n.y >= -1e-7, "the floor's winding");
            for v in t {
                let q = Vec3::from(v.position);
                assert!(q.y.abs() < 1e-6 && (v.uv[0] - q.x).abs() < 1e-4 && (v.uv[1] - q.z).abs() < 1e-4);
            }
        }
        // The box's shadow on the floor: its 0.4 × 0.5 m footprint stretched by its 1 m
        // height along the light, about 0.5 m², widened by the margins and the squares.
        assert!(area > 0.3 && area < 2.5, "patch of {area} m² (the floor: 36)");
        // Points under the caster along the light, moved across it by up to the margin.
        let mut tested = 0;
        for k in 0..3000 {
            let q = points[k % points.len()];
            let s = sample(k as u32 + 7);
            let across = (s - Vec3::splat(0.5)) * 2.0 * margin * 0.99;
            let across = across - towards * across.dot(towards);
            let on_floor = q + across - towards * ((q + across).y / towards.y);
            if on_floor.x.abs() < 3.0 && on_floor.z.abs() < 3.0 {
                tested += 1;
                assert!(in_pieces(&pieces, on_floor) > 0, "{on_floor} (under {q}) in no piece");
            }
        }
        assert!(tested > 2000);
        // Far from the shadow: no piece.
        assert_eq!(in_pieces(&pieces, Vec3::new(-2.0, 0.0, 2.0)), 0);
        assert_eq!(in_pieces(&pieces, Vec3::new(2.5, 0.0, -2.5)), 0);
    }

    #[test]
    fn the_hull_is_convex_and_holds_its_points() {
        let pts: Vec<Vec2> = (0..500).map(|k| sample(k).truncate() * 2.0 - Vec2::ONE).collect();
        let h = hull(pts.clone());
        assert!(h.len() >= 3);
        for k in 0..h.len() {
            let (a, b) = (h[k], h[(k + 1) % h.len()]);
            for &q in &pts {
                assert!((b - a).perp_dot(q - a) >= -1e-6, "{q} outside the edge {a}–{b}");
            }
        }
        assert_eq!(hull(vec![Vec2::ONE, Vec2::ONE]), vec![Vec2::ONE]);
        assert!(hull(Vec::new()).is_empty());
    }

    /// A receiver in front of the casters along the light (a shelf above them) gets no
    /// piece; bad indices are skipped.
    #[test]
    fn receivers_nearer_the_light_are_left_alone() {
        let (light, _) = light();
        let mut columns = ShadowPrisms::new(light);
        columns.add([Vec3::new(0.0, 0.5, 0.0), Vec3::new(0.1, 0.6, 0.0)], 0.05, 0.03);
        let shelf = Mesh {
            vertices: [(-3.0, 3.0), (3.0, 3.0), (3.0, -3.0), (-3.0, -3.0)]
                .map(|(x, z)| vertex(Vec3::new(x, 2.5, z)))
                .to_vec(),
            indices: vec![0, 1, 2, 0, 2, 3],
        };
        let mut out = Vec::new();
        columns.select(&shelf, Mat4::IDENTITY, |_, _| 0.0, &mut out);
        assert!(out.is_empty(), "{} pieces above the caster", out.len() / 3);
        columns.select(&Mesh { indices: vec![0, 1, 9], ..floor() }, Mat4::IDENTITY, |_, _| 0.0, &mut out);
        assert!(out.is_empty());
        // Placed by a model transform: the floor moved up 2.5 m is the shelf.
        columns.select(&floor(), Mat4::from_translation(Vec3::new(0.0, 2.5, 0.0)), |_, _| 0.0, &mut out);
        assert!(out.is_empty());
        columns.select(&floor(), Mat4::IDENTITY, |_, _| 0.0, &mut out);
        assert!(!out.is_empty());
        // Widened for the pixels' footprint: more floor, and the widening reaches the points
        // that far beyond the volume.
        let area = |v: &[Vertex]| -> f32 {
            v.chunks_exact(3)
                .map(|t| {
                    let p: Vec<Vec3> = t.iter().map(|v| Vec3::from(v.position)).collect();
                    0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length()
                })
                .sum()
        };
        let mut wide = Vec::new();
        columns.select(&floor(), Mat4::IDENTITY, |_, n| if n.y > 0.5 { 0.2 } else { 0.0 }, &mut wide);
        assert!(area(&wide) > area(&out) + 0.3, "{} m² widened, {} m² not", area(&wide), area(&out));
    }

    #[test]
    fn screen_area_counts_what_the_view_shows() {
        let view_proj = vistel_scene::orthographic(0.0, 1.0, 0.0, 1.0, -1.0, 1.0);
        let tri = [Vec3::ZERO, Vec3::new(1.0, 0.0, 0.0), Vec3::new(1.0, 1.0, 0.0)].map(vertex);
        let a = screen_area(&tri, Mat4::IDENTITY, view_proj, 100, 50, false);
        assert!((a - 2500.0).abs() < 1e-3, "half the image: {a}");
        // Turned away: culled, unless two-sided.
        let back = [tri[0], tri[2], tri[1]];
        assert_eq!(screen_area(&back, Mat4::IDENTITY, view_proj, 100, 50, false), 0.0);
        assert!((screen_area(&back, Mat4::IDENTITY, view_proj, 100, 50, true) - 2500.0).abs() < 1e-3);
        // Reaching past the image: only its part inside.
        let big = [Vec3::new(-1.0, -1.0, 0.0), Vec3::new(3.0, -1.0, 0.0), Vec3::new(-1.0, 3.0, 0.0)].map(vertex);
        assert!((screen_area(&big, Mat4::IDENTITY, view_proj, 100, 50, false) - 5000.0).abs() < 1e-2);
        // Half behind a perspective eye: the part in front, not the whole image.
        let eye = vistel_scene::perspective(1.0, 2.0, 0.1, 10.0);
        let floor = [Vec3::new(-1.0, -1.0, 1.0), Vec3::new(1.0, -1.0, -3.0), Vec3::new(-1.0, -1.0, -3.0)].map(vertex);
        let a = screen_area(&floor, Mat4::IDENTITY, eye, 100, 50, true);
        assert!(a > 0.0 && a < 5000.0, "{a}");
    }
}
