//! Triangle meshes for rendering, and a builder for simple solids.

use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Quat, Vec2, Vec3, Vec4};

/// One vertex. WGSL twin: `VertexIn` in `shaders/lit.wgsl` (locations 0–3).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Vertex {
    /// Position (model space, metres).
    pub position: [f32; 3],
    /// Unit normal.
    pub normal: [f32; 3],
    /// Texture coordinates.
    pub uv: [f32; 2],
    /// Linear RGBA colour, multiplied with the material.
    pub color: [f32; 4],
}
const _: () = assert!(std::mem::size_of::<Vertex>() == 48);

/// An indexed triangle mesh (counter-clockwise front faces).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertices.
    pub vertices: Vec<Vertex>,
    /// Triangle indices.
    pub indices: Vec<u32>,
}

impl Mesh {
    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }

    /// Appends `other` transformed by `m` (normals by its inverse transpose).
    pub fn append(&mut self, other: &Mesh, m: Mat4) {
        let base = self.vertices.len() as u32;
        let nm = m.inverse().transpose();
        self.vertices.extend(other.vertices.iter().map(|v| Vertex {
            position: m.transform_point3(Vec3::from(v.position)).to_array(),
            normal: nm.transform_vector3(Vec3::from(v.normal)).normalize_or_zero().to_array(),
            ..*v
        }));
        self.indices.extend(other.indices.iter().map(|i| i + base));
    }

    /// Model-space bounds `(min, max)`; `None` when empty.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let mut it = self.vertices.iter().map(|v| Vec3::from(v.position));
        let first = it.next()?;
        Some(it.fold((first, first), |(lo, hi), p| (lo.min(p), hi.max(p))))
    }
}

/// Builds meshes from boxes, cylinders, spheres and discs, each with a colour.
#[derive(Debug, Clone, Default)]
pub struct MeshBuilder {
    mesh: Mesh,
}

impl MeshBuilder {
    /// An empty builder.
    pub fn new() -> Self {
        Self::default()
    }

    /// The mesh built so far.
    pub fn finish(self) -> Mesh {
        self.mesh
    }

    /// Adds a vertex; its index.
    pub fn vertex(&mut self, p: Vec3, n: Vec3, uv: Vec2, c: Vec4) -> u32 {
        self.mesh.vertices.push(Vertex {
            position: p.to_array(),
            normal: n.to_array(),
            uv: uv.to_array(),
            color: c.to_array(),
        });
        (self.mesh.vertices.len() - 1) as u32
    }

    /// A quad `a b c d` (counter-clockwise seen from its front), UV scaled by `uv_scale`.
    pub fn quad(&mut self, a: Vec3, b: Vec3, c: Vec3, d: Vec3, color: Vec4, uv_scale: Vec2) -> &mut Self {
        let n = (b - a).cross(d - a).normalize_or_zero();
        let i = [
            self.vertex(a, n, Vec2::new(0.0, 0.0) * uv_scale, color),
            self.vertex(b, n, Vec2::new(1.0, 0.0) * uv_scale, color),
            self.vertex(c, n, Vec2::new(1.0, 1.0) * uv_scale, color),
            self.vertex(d, n, Vec2::new(0.0, 1.0) * uv_scale, color),
        ];
        self.mesh.indices.extend([i[0], i[1], i[2], i[0], i[2], i[3]]);
        self
    }

    /// An axis-aligned box centred at `c` with edge lengths `size`, rotated by `rot`.
    /// UVs are in metres (for tiling textures).
    pub fn cuboid(&mut self, c: Vec3, size: Vec3, rot: Quat, color: Vec4) -> &mut Self {
        let h = size * 0.5;
        let p = |x: f32, y: f32, z: f32| c + rot * (Vec3::new(x, y, z) * h);
        let faces = [
            ([p(1., -1., 1.), p(1., -1., -1.), p(1., 1., -1.), p(1., 1., 1.)], Vec2::new(size.z, size.y)),
            ([p(-1., -1., -1.), p(-1., -1., 1.), p(-1., 1., 1.), p(-1., 1., -1.)], Vec2::new(size.z, size.y)),
            ([p(-1., 1., 1.), p(1., 1., 1.), p(1., 1., -1.), p(-1., 1., -1.)], Vec2::new(size.x, size.z)),
            ([p(-1., -1., -1.), p(1., -1., -1.), p(1., -1., 1.), p(-1., -1., 1.)], Vec2::new(size.x, size.z)),
            ([p(-1., -1., 1.), p(1., -1., 1.), p(1., 1., 1.), p(-1., 1., 1.)], Vec2::new(size.x, size.y)),
            ([p(1., -1., -1.), p(-1., -1., -1.), p(-1., 1., -1.), p(1., 1., -1.)], Vec2::new(size.x, size.y)),
        ];
        for ([a, b, cc, d], uv) in faces {
            self.quad(a, b, cc, d, color, uv);
        }
        self
    }

    /// Segment `k` of `n` of a vertical tube's side (see [`MeshBuilder::tube`]); the unit
    /// directions of its two edges.
    #[allow(clippy::too_many_arguments)]
    fn side_segment(
        &mut self,
        base: Vec3,
        r_bottom: f32,
        r_top: f32,
        height: f32,
        k: u32,
        n: u32,
        color: Vec4,
    ) -> [Vec3; 2] {
        let slope = (r_bottom - r_top) / height.max(1e-6);
        let (a0, a1) = (k as f32 / n as f32 * std::f32::consts::TAU, (k + 1) as f32 / n as f32 * std::f32::consts::TAU);
        let (d0, d1) = (Vec3::new(a0.cos(), 0.0, -a0.sin()), Vec3::new(a1.cos(), 0.0, -a1.sin()));
        let up = Vec3::Y * height;
        let (n0, n1) = ((d0 + Vec3::Y * slope).normalize(), (d1 + Vec3::Y * slope).normalize());
        let u0 = k as f32 / n as f32;
        let u1 = (k + 1) as f32 / n as f32;
        let i = [
            self.vertex(base + d0 * r_bottom, n0, Vec2::new(u0, 1.0), color),
            self.vertex(base + d1 * r_bottom, n1, Vec2::new(u1, 1.0), color),
            self.vertex(base + up + d1 * r_top, n1, Vec2::new(u1, 0.0), color),
            self.vertex(base + up + d0 * r_top, n0, Vec2::new(u0, 0.0), color),
        ];
        self.mesh.indices.extend([i[0], i[1], i[2], i[0], i[2], i[3]]);
        [d0, d1]
    }

    /// The side of a vertical tube (a cylinder without caps), as [`MeshBuilder::cylinder`]
    /// makes it.
    pub fn tube(
        &mut self,
        base: Vec3,
        r_bottom: f32,
        r_top: f32,
        height: f32,
        segments: u32,
        color: Vec4,
    ) -> &mut Self {
        let n = segments.clamp(3, 256);
        for k in 0..n {
            self.side_segment(base, r_bottom, r_top, height, k, n, color);
        }
        self
    }

    /// Adds a triangle of vertices already added (counter-clockwise seen from its front).
    pub fn triangle(&mut self, a: u32, b: u32, c: u32) -> &mut Self {
        self.mesh.indices.extend([a, b, c]);
        self
    }

    /// A capped vertical cylinder (or frustum: `r_top ≠ r_bottom`) standing on `base`.
    pub fn cylinder(
        &mut self,
        base: Vec3,
        r_bottom: f32,
        r_top: f32,
        height: f32,
        segments: u32,
        color: Vec4,
    ) -> &mut Self {
        let n = segments.clamp(3, 256);
        for k in 0..n {
            let [d0, d1] = self.side_segment(base, r_bottom, r_top, height, k, n, color);
            // Caps.
            for (y, r, normal, flip) in [(height, r_top, Vec3::Y, false), (0.0, r_bottom, -Vec3::Y, true)] {
                if r <= 0.0 {
                    continue;
                }
                let c = self.vertex(base + Vec3::Y * y, normal, Vec2::splat(0.5), color);
                let e0 = self.vertex(
                    base + Vec3::Y * y + d0 * r,
                    normal,
                    Vec2::new(0.5 + 0.5 * d0.x, 0.5 + 0.5 * d0.z),
                    color,
                );
                let e1 = self.vertex(
                    base + Vec3::Y * y + d1 * r,
                    normal,
                    Vec2::new(0.5 + 0.5 * d1.x, 0.5 + 0.5 * d1.z),
                    color,
                );
                if flip {
                    self.mesh.indices.extend([c, e1, e0]);
                } else {
                    self.mesh.indices.extend([c, e0, e1]);
                }
            }
        }
        self
    }

    /// A UV sphere (or ellipsoid with `radii`) centred at `c`.
    pub fn ellipsoid(&mut self, c: Vec3, radii: Vec3, rings: u32, segments: u32, color: Vec4) -> &mut Self {
        let (rings, segments) = (rings.clamp(2, 128), segments.clamp(3, 256));
        let base = self.mesh.vertices.len() as u32;
        for r in 0..=rings {
            let th = r as f32 / rings as f32 * std::f32::consts::PI;
            for s in 0..=segments {
                let ph = s as f32 / segments as f32 * std::f32::consts::TAU;
                let d = Vec3::new(th.sin() * ph.cos(), th.cos(), -th.sin() * ph.sin());
                let n = (d / radii).normalize_or_zero();
                self.vertex(c + d * radii, n, Vec2::new(s as f32 / segments as f32, r as f32 / rings as f32), color);
            }
        }
        let row = segments + 1;
        for r in 0..rings {
            for s in 0..segments {
                let (a, b) = (base + r * row + s, base + (r + 1) * row + s);
                self.mesh.indices.extend([a, b, b + 1, a, b + 1, a + 1]);
            }
        }
        self
    }
}
