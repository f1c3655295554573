//! The GPU-ready form of a polyblob: a radial cube map per centre, which a compute shader can
//! sample without walking a BVH.
//!
//! For a direction with major axis `m` the cube-face coordinates are `c = p / |pₘ|` (with
//! `p = P − s`); the map stores `S(c) = |c| / r(ω)` where `r` is the distance from `s` to the
//! mesh. Then the distance ratio is `g_W(P) = |pₘ| · S(c)`. Over a planar face `S` is linear
//! in the face coordinates, so bilinear interpolation is exact inside texels covered by one
//! triangle; error appears only where texels straddle mesh edges. Texels sit on face corners
//! (`N × N` per face, edges shared between faces), so the map is continuous across seams.
//! Attributes (UV, blend factor) are stored per texel too.

use crate::attributes::Attributes;
use crate::mesh::TriMesh;
use crate::radial::RadialMesh;
use bytemuck::{Pod, Zeroable};
use glam::{DVec2, DVec3};

/// One texel of a radial cube map. WGSL twin: `RadialTexel` in `shaders/radial_map.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct RadialTexel {
    /// `S = |c| / r`: the inverse radius in cube-face units.
    pub inv_radius: f32,
    /// Texture coordinate u of the surface point in this direction.
    pub u: f32,
    /// Texture coordinate v.
    pub v: f32,
    /// Directional blend factor.
    pub blend: f32,
}
const _: () = assert!(std::mem::size_of::<RadialTexel>() == 16);

/// A radial cube map of one mesh seen from one centre.
#[derive(Debug, Clone)]
pub struct RadialCubeMap {
    centre: DVec3,
    resolution: usize,
    /// `6 · N · N` texels; face `f = 2m + (negative ? 1 : 0)`, row-major `(j, i)`.
    texels: Vec<RadialTexel>,
}

/// Face axes: major axis and the two others.
fn axes(m: usize) -> (usize, usize) {
    ((m + 1) % 3, (m + 2) % 3)
}

impl RadialCubeMap {
    /// Default texels per face edge. Measured by `tests/gpu_form.rs` (max surface error over
    /// random points of the mesh, relative to the bounding-box diagonal): a thin forearm
    /// limb (0.26 m × 0.04 m, 5120 triangles) needs 48 for 0.46% (32 gives 0.79%); a bumpy
    /// blob is at 0.11% with 48. 216 KiB per map.
    pub const DEFAULT_RESOLUTION: usize = 48;

    /// Bakes the map of `mesh` (already checked star-shaped from `centre`) at `resolution`
    /// texels per face edge (≥ 2).
    pub fn bake(mesh: &RadialMesh, centre: DVec3, resolution: usize) -> Self {
        let n = resolution.clamp(2, 4096);
        let mut texels = Vec::with_capacity(6 * n * n);
        for face in 0..6 {
            let (m, sign) = (face / 2, if face % 2 == 0 { 1.0 } else { -1.0 });
            let (a, b) = axes(m);
            for j in 0..n {
                for i in 0..n {
                    let mut c = DVec3::ZERO;
                    c[m] = sign;
                    c[a] = -1.0 + 2.0 * i as f64 / (n - 1) as f64;
                    c[b] = -1.0 + 2.0 * j as f64 / (n - 1) as f64;
                    let hit = mesh.query(centre, centre + c);
                    let attr = mesh.mesh().attributes_at(hit.triangle as usize, hit.barycentric);
                    texels.push(RadialTexel {
                        inv_radius: hit.ratio as f32,
                        u: attr.uv.x as f32,
                        v: attr.uv.y as f32,
                        blend: attr.blend as f32,
                    });
                }
            }
        }
        RadialCubeMap { centre, resolution: n, texels }
    }

    /// Convenience: bake straight from a mesh.
    pub fn bake_mesh(mesh: &TriMesh, centre: DVec3, resolution: usize) -> crate::Result<Self> {
        mesh.check_star_shaped(centre, 0)?;
        Ok(Self::bake(&RadialMesh::new(mesh.clone()), centre, resolution))
    }

    /// Texels per face edge.
    pub fn resolution(&self) -> usize {
        self.resolution
    }

    /// The centre the map was baked from.
    pub fn centre(&self) -> DVec3 {
        self.centre
    }

    /// The texels (GPU upload order).
    pub fn texels(&self) -> &[RadialTexel] {
        &self.texels
    }

    /// Bytes of GPU memory the map needs.
    pub fn byte_size(&self) -> usize {
        std::mem::size_of_val(self.texels.as_slice())
    }

    /// Face, bilinear texel corner and weights for `p` relative to the centre.
    fn locate(&self, p: DVec3) -> (usize, usize, usize, f64, f64, DVec3) {
        let q = if p.length_squared() > 0.0 { p } else { DVec3::Y };
        let aq = q.abs();
        let m = if aq.x >= aq.y && aq.x >= aq.z {
            0
        } else if aq.y >= aq.z {
            1
        } else {
            2
        };
        let face = 2 * m + usize::from(q[m] < 0.0);
        let (a, b) = axes(m);
        let pm = aq[m];
        let c = DVec3::new(q[a] / pm, q[b] / pm, pm);
        let scale = (self.resolution - 1) as f64;
        let x = ((c.x + 1.0) * 0.5 * scale).clamp(0.0, scale);
        let y = ((c.y + 1.0) * 0.5 * scale).clamp(0.0, scale);
        let i = (x.floor() as usize).min(self.resolution - 2);
        let j = (y.floor() as usize).min(self.resolution - 2);
        (face, i, j, x - i as f64, y - j as f64, c)
    }

    fn texel(&self, face: usize, i: usize, j: usize) -> &RadialTexel {
        &self.texels[(face * self.resolution + j) * self.resolution + i]
    }

    /// The distance ratio `|sP| / |sP'|` and its gradient, from the map.
    pub fn ratio(&self, point: DVec3) -> (f64, DVec3) {
        let p = point - self.centre;
        if p.length_squared() == 0.0 {
            return (0.0, DVec3::ZERO);
        }
        let (face, i, j, fx, fy, c) = self.locate(p);
        let s = |di, dj| self.texel(face, i + di, j + dj).inv_radius as f64;
        let (s00, s10, s01, s11) = (s(0, 0), s(1, 0), s(0, 1), s(1, 1));
        let sv = (1.0 - fx) * (1.0 - fy) * s00 + fx * (1.0 - fy) * s10 + (1.0 - fx) * fy * s01 + fx * fy * s11;
        let half = 0.5 * (self.resolution - 1) as f64;
        let ds_du = ((1.0 - fy) * (s10 - s00) + fy * (s11 - s01)) * half;
        let ds_dv = ((1.0 - fx) * (s01 - s00) + fx * (s11 - s10)) * half;
        let m = face / 2;
        let (a, b) = axes(m);
        let pm = p[m].abs();
        let sign = p[m].signum();
        // u = p_a/|p_m|, v = p_b/|p_m|.
        let mut du = DVec3::ZERO;
        du[a] = 1.0 / pm;
        du[m] = -c.x * sign / pm;
        let mut dv = DVec3::ZERO;
        dv[b] = 1.0 / pm;
        dv[m] = -c.y * sign / pm;
        let mut grad = (du * ds_du + dv * ds_dv) * pm;
        grad[m] += sign * sv;
        (pm * sv, grad)
    }

    /// Attributes (UV and blend) interpolated from the map.
    pub fn attributes(&self, point: DVec3) -> Attributes {
        let (face, i, j, fx, fy, _) = self.locate(point - self.centre);
        let w = [(1.0 - fx) * (1.0 - fy), fx * (1.0 - fy), (1.0 - fx) * fy, fx * fy];
        let t = [
            self.texel(face, i, j),
            self.texel(face, i + 1, j),
            self.texel(face, i, j + 1),
            self.texel(face, i + 1, j + 1),
        ];
        let mix = |f: fn(&RadialTexel) -> f32| t.iter().zip(w).map(|(t, w)| f(t) as f64 * w).sum::<f64>();
        Attributes { uv: DVec2::new(mix(|t| t.u), mix(|t| t.v)), blend: mix(|t| t.blend), ..Default::default() }
    }
}
