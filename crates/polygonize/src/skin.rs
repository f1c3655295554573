//! Linear-blend skinning of the same avatar: the familiar baseline the implicit model is
//! compared with (paper Fig. 10). The rest-pose surface is polygonized once; each vertex gets
//! up to four bone weights from the segments' fields there (a segment's weight goes to its
//! bone), and each frame the vertices are blended by the bones' skinning transforms.

use crate::ShadedMesh;
use glam::{DQuat, DVec3, DVec4, Vec3};
use vistel_avatar::{Body, Pose, PosedBody};
use vistel_field::Primitive;

/// A skinned mesh in the rest pose.
#[derive(Debug, Clone, Default)]
pub struct SkinnedMesh {
    /// Rest-pose positions.
    pub positions: Vec<DVec3>,
    /// Rest-pose normals.
    pub normals: Vec<DVec3>,
    /// Colours.
    pub colors: Vec<DVec4>,
    /// Triangles.
    pub triangles: Vec<[u32; 3]>,
    /// Up to four bones per vertex (canonical bone indices).
    pub joints: Vec<[u16; 4]>,
    /// Their weights (sum 1).
    pub weights: Vec<[f32; 4]>,
}

impl SkinnedMesh {
    /// The same skin with its edges shorter than `share` of `cell` collapsed (for drawing:
    /// see [`crate::simplify`]); the vertices kept keep their weights.
    pub fn simplified(&self, cell: f64, share: f64) -> SkinnedMesh {
        let n = self.positions.len();
        if [self.normals.len(), self.colors.len(), self.joints.len(), self.weights.len()].iter().any(|&l| l != n) {
            return self.clone();
        }
        let c = crate::simplify::collapse(
            &self.positions,
            &self.triangles,
            share * cell,
            crate::simplify::TOLERANCE * cell,
        );
        SkinnedMesh {
            positions: c.pick(&self.positions),
            normals: c.pick(&self.normals),
            colors: c.pick(&self.colors),
            joints: c.pick(&self.joints),
            weights: c.pick(&self.weights),
            triangles: c.triangles,
        }
    }

    /// The skinning mesh as drawn: the body's rest pose polygonized as the model's drawn skins
    /// are (marching cubes, [`crate::DrawnSurfaces`]), its short edges collapsed at `share` of
    /// `cell` (see [`SkinnedMesh::simplified`]); an imported figure's own mesh as it is; a
    /// share of 0, [`SkinnedMesh::new`]'s mesh as it is.
    pub fn for_display(body: &Body, cell: f64, share: f64) -> SkinnedMesh {
        if share > 0.0 && body.skin.is_none() {
            SkinnedMesh::with(body, cell, true).simplified(cell, share)
        } else {
            SkinnedMesh::new(body, cell)
        }
    }

    /// The body's own skin when it came with one (an imported figure: its mesh and weights);
    /// else `body` polygonized in the rest pose at `cell`, with weights derived from the
    /// segments' fields.
    pub fn new(body: &Body, cell: f64) -> SkinnedMesh {
        SkinnedMesh::with(body, cell, false)
    }

    /// [`SkinnedMesh::new`], the rest pose polygonized to be drawn with `drawn`
    /// ([`crate::polygonize_body_with`]).
    fn with(body: &Body, cell: f64, drawn: bool) -> SkinnedMesh {
        if let Some(skin) = &body.skin {
            return SkinnedMesh {
                normals: crate::hybrid::vertex_normals(&skin.positions, &skin.triangles),
                positions: skin.positions.clone(),
                colors: skin.colors.clone(),
                triangles: skin.triangles.clone(),
                joints: skin.joints.clone(),
                weights: skin.weights.clone(),
            };
        }
        let Ok(rest) = PosedBody::new(body, &Pose::rest(Vec3::ZERO)) else { return SkinnedMesh::default() };
        let meshes: Vec<ShadedMesh> = crate::polygonize_body_with(&rest, cell, drawn);
        let mut out = SkinnedMesh::default();
        for (oi, m) in meshes.iter().enumerate() {
            let base = out.positions.len() as u32;
            let segs: Vec<usize> = body.objects.get(oi).map(|o| o.segments.clone()).unwrap_or_default();
            for &p in &m.mesh.positions {
                // Each segment's field value goes to its bone; a skin segment's is grown a
                // little beyond its support so every vertex gets a weight (once per skin
                // segment: the primitives under the skin add none of that).
                let mut w: Vec<(u16, f64)> = segs
                    .iter()
                    .map(|&s| {
                        let seg = &body.segments[s];
                        let prim = &seg.primitive;
                        let grown = if seg.layer.is_none() {
                            1e-6 / (1.0 + (p - prim.bounds().center()).length_squared())
                        } else {
                            0.0
                        };
                        (seg.bone.index() as u16, prim.value(p) + grown)
                    })
                    .collect();
                // Merge segments sharing a bone, strongest first.
                w.sort_by_key(|x| x.0);
                w.dedup_by(|a, b| {
                    if a.0 == b.0 {
                        b.1 += a.1;
                        true
                    } else {
                        false
                    }
                });
                w.sort_by(|a, b| b.1.total_cmp(&a.1));
                w.truncate(4);
                let sum: f64 = w.iter().map(|x| x.1).sum::<f64>().max(1e-300);
                let mut joints = [0u16; 4];
                let mut weights = [0f32; 4];
                for (k, (j, v)) in w.iter().enumerate() {
                    joints[k] = *j;
                    weights[k] = (*v / sum) as f32;
                }
                out.joints.push(joints);
                out.weights.push(weights);
            }
            out.positions.extend(&m.mesh.positions);
            out.normals.extend(&m.normals);
            out.colors.extend(&m.colors);
            out.triangles.extend(m.mesh.triangles.iter().map(|t| t.map(|v| v + base)));
        }
        out
    }

    /// CPU reference: positions and normals blended by the bones' skinning transforms
    /// (`x ↦ R x + t` per canonical bone).
    pub fn skin(&self, transforms: &[(DQuat, DVec3)]) -> (Vec<DVec3>, Vec<DVec3>) {
        let mut pos = Vec::with_capacity(self.positions.len());
        let mut nor = Vec::with_capacity(self.positions.len());
        for i in 0..self.positions.len() {
            let (mut p, mut n) = (DVec3::ZERO, DVec3::ZERO);
            for k in 0..4 {
                let w = self.weights[i][k] as f64;
                if w == 0.0 {
                    continue;
                }
                let (r, t) =
                    transforms.get(self.joints[i][k] as usize).copied().unwrap_or((DQuat::IDENTITY, DVec3::ZERO));
                p += (r * self.positions[i] + t) * w;
                n += (r * self.normals[i]) * w;
            }
            pos.push(p);
            nor.push(n.normalize_or(DVec3::Y));
        }
        (pos, nor)
    }
}

impl SkinnedMesh {
    /// Dual-quaternion skinning (Kavan et al. 2007): the bones' rigid transforms blended as
    /// unit dual quaternions (signs aligned to the first bone), so bent joints keep their
    /// volume better than with linear blending; no candy-wrapper collapse on twists.
    pub fn skin_dual_quaternion(&self, transforms: &[(DQuat, DVec3)]) -> (Vec<DVec3>, Vec<DVec3>) {
        // (real, dual) with dual = ½ t · real.
        let dq = |(r, t): (DQuat, DVec3)| (r, DQuat::from_xyzw(t.x, t.y, t.z, 0.0) * r * 0.5);
        let mut pos = Vec::with_capacity(self.positions.len());
        let mut nor = Vec::with_capacity(self.positions.len());
        for i in 0..self.positions.len() {
            let mut real = DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0);
            let mut dual = DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0);
            let mut pivot: Option<DQuat> = None;
            for k in 0..4 {
                let w = self.weights[i][k] as f64;
                if w == 0.0 {
                    continue;
                }
                let t = transforms.get(self.joints[i][k] as usize).copied().unwrap_or((DQuat::IDENTITY, DVec3::ZERO));
                let (mut r, mut d) = dq(t);
                let p = *pivot.get_or_insert(r);
                if p.dot(r) < 0.0 {
                    r = -r;
                    d = -d;
                }
                real += r * w;
                dual += d * w;
            }
            let len = real.length();
            if len < 1e-12 {
                pos.push(self.positions[i]);
                nor.push(self.normals[i]);
                continue;
            }
            let (real, dual) = (real * (1.0 / len), dual * (1.0 / len));
            // Translation t = 2 · dual · conj(real) (vector part).
            let t = dual * real.conjugate() * 2.0;
            pos.push(real * self.positions[i] + DVec3::new(t.x, t.y, t.z));
            nor.push((real * self.normals[i]).normalize_or(DVec3::Y));
        }
        (pos, nor)
    }
}

/// The skinning transforms of every canonical bone for `pose`.
pub fn bone_transforms(body: &Body, pose: &Pose) -> Vec<(DQuat, DVec3)> {
    match PosedBody::new(body, pose) {
        Ok(p) => {
            (0..vistel_humanoid::BONE_COUNT).map(|k| p.skinning(k).unwrap_or((DQuat::IDENTITY, DVec3::ZERO))).collect()
        }
        Err(_) => vec![(DQuat::IDENTITY, DVec3::ZERO); vistel_humanoid::BONE_COUNT],
    }
}
