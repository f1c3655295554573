//! Reading a skinned glTF figure: the skin's joints with their bind transforms, and the
//! skinned mesh welded into one closed surface with UVs, per-vertex colour sampled from the
//! base-colour texture, and normalised joint weights. Everything is in the figure's bind pose
//! in glTF world space (metres, +Y up); [`crate::import`] turns it into a [`crate::Body`].

use crate::error::{AvatarError, Result};
use glam::{DMat4, DVec2, DVec3, DVec4};
use std::collections::HashMap;
use std::path::Path;

/// One joint of a glTF skin.
#[derive(Debug, Clone)]
pub struct SkinJoint {
    /// Node name (may be empty: many exporters leave joints unnamed).
    pub name: String,
    /// glTF node index.
    pub node: usize,
    /// Parent among the skin's joints (`None` for the skin's root).
    pub parent: Option<usize>,
    /// Bind-pose world transform of the joint (`C · IBM⁻¹`).
    pub bind: DMat4,
}

/// A skinned figure in its bind pose.
#[derive(Debug, Clone)]
pub struct SkinnedFigure {
    /// Where it came from (for messages).
    pub source: String,
    /// The skin's joints, parents before children.
    pub joints: Vec<SkinJoint>,
    /// Welded vertex positions, bind pose, glTF world space.
    pub positions: Vec<DVec3>,
    /// One UV per welded vertex (the first corner's, where a UV seam split it).
    pub uvs: Vec<DVec2>,
    /// Linear RGBA colour per welded vertex: base colour × texture at its UV.
    pub colors: Vec<DVec4>,
    /// Up to four (joint, weight) influences per vertex, weights summing to 1.
    pub weights: Vec<[(u16, f32); 4]>,
    /// Triangles over the welded vertices (degenerate ones dropped).
    pub triangles: Vec<[u32; 3]>,
    /// What was noticed on the way (for the import report).
    pub notes: Vec<String>,
}

/// Whether `path` names a glTF file (`.gltf` or `.glb`, any case).
pub fn is_gltf_path(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("gltf") || e.eq_ignore_ascii_case("glb"))
}

fn err(source: &str, message: impl Into<String>) -> AvatarError {
    AvatarError::Import { source_name: source.to_string(), message: message.into() }
}

fn mat(m: [[f32; 4]; 4]) -> DMat4 {
    DMat4::from_cols_array_2d(&m.map(|c| c.map(f64::from)))
}

/// Parents of every node, refusing nodes with two parents and cycles.
pub(crate) fn node_parents(source: &str, doc: &gltf::Document) -> Result<Vec<Option<usize>>> {
    let n = doc.nodes().len();
    let mut parents = vec![None; n];
    for node in doc.nodes() {
        for c in node.children() {
            if parents[c.index()].is_some() {
                return Err(err(source, format!("node {} has two parents", c.index())));
            }
            parents[c.index()] = Some(node.index());
        }
    }
    for start in 0..n {
        let (mut at, mut steps) = (start, 0);
        while let Some(p) = parents[at] {
            at = p;
            steps += 1;
            if steps > n {
                return Err(err(source, format!("the node hierarchy has a cycle through node {start}")));
            }
        }
    }
    Ok(parents)
}

/// World transforms of every node from local transforms `local` and `parents` (acyclic).
pub(crate) fn globals(parents: &[Option<usize>], local: &[DMat4]) -> Vec<DMat4> {
    let mut out: Vec<Option<DMat4>> = vec![None; local.len()];
    fn get(i: usize, parents: &[Option<usize>], local: &[DMat4], out: &mut Vec<Option<DMat4>>) -> DMat4 {
        if let Some(m) = out[i] {
            return m;
        }
        let m = match parents[i] {
            Some(p) => get(p, parents, local, out) * local[i],
            None => local[i],
        };
        out[i] = Some(m);
        m
    }
    (0..local.len()).map(|i| get(i, parents, local, &mut out)).collect()
}

fn srgb_to_linear(c: f64) -> f64 {
    if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
}

/// Bilinear, repeating texture lookup of an 8-bit image (linear RGBA out).
fn sample(img: &gltf::image::Data, uv: DVec2) -> Option<DVec4> {
    use gltf::image::Format;
    let channels = match img.format {
        Format::R8 => 1,
        Format::R8G8 => 2,
        Format::R8G8B8 => 3,
        Format::R8G8B8A8 => 4,
        _ => return None,
    };
    let (w, h) = (img.width as usize, img.height as usize);
    if w == 0 || h == 0 || img.pixels.len() < w * h * channels {
        return None;
    }
    let texel = |x: i64, y: i64| {
        let (x, y) = (x.rem_euclid(w as i64) as usize, y.rem_euclid(h as i64) as usize);
        let p = &img.pixels[(y * w + x) * channels..][..channels];
        let c = |k: usize| f64::from(p[k.min(channels - 1)]) / 255.0;
        let rgb = if channels >= 3 { [c(0), c(1), c(2)] } else { [c(0); 3] };
        DVec4::new(
            srgb_to_linear(rgb[0]),
            srgb_to_linear(rgb[1]),
            srgb_to_linear(rgb[2]),
            if channels == 4 { c(3) } else { 1.0 },
        )
    };
    let (fx, fy) = (uv.x.fract().rem_euclid(1.0) * w as f64 - 0.5, uv.y.fract().rem_euclid(1.0) * h as f64 - 0.5);
    let (x0, y0) = (fx.floor(), fy.floor());
    let (tx, ty) = (fx - x0, fy - y0);
    let (x0, y0) = (x0 as i64, y0 as i64);
    let top = texel(x0, y0).lerp(texel(x0 + 1, y0), tx);
    let bottom = texel(x0, y0 + 1).lerp(texel(x0 + 1, y0 + 1), tx);
    Some(top.lerp(bottom, ty))
}

/// How a mesh's vertices are weighted.
#[derive(Clone, Copy)]
enum Influence<'a> {
    /// From JOINTS_0/WEIGHTS_0, skin joint indices mapped through the new order.
    Skin(&'a [usize]),
    /// Wholly to one joint (a rigid part).
    Rigid(u16),
}

/// Parents (nearest joint ancestor) of `joint_nodes` and an order with parents first;
/// refuses joints that form more than one tree.
fn order_joints(
    source: &str,
    joint_nodes: &[usize],
    node_parents: &[Option<usize>],
    what: &str,
) -> Result<(Vec<usize>, Vec<Option<usize>>)> {
    let index_of: HashMap<usize, usize> = joint_nodes.iter().enumerate().map(|(i, &n)| (n, i)).collect();
    if index_of.len() != joint_nodes.len() {
        return Err(err(source, format!("{what} list a node twice")));
    }
    let joint_parent = |n: usize| {
        let mut at = node_parents[n];
        while let Some(p) = at {
            if let Some(&j) = index_of.get(&p) {
                return Some(j);
            }
            at = node_parents[p];
        }
        None
    };
    let parents: Vec<Option<usize>> = joint_nodes.iter().map(|&n| joint_parent(n)).collect();
    let roots: Vec<usize> = (0..joint_nodes.len()).filter(|&j| parents[j].is_none()).collect();
    if roots.len() != 1 {
        return Err(err(source, format!("{what} form {} trees; one skeleton is needed", roots.len())));
    }
    let mut order: Vec<usize> = Vec::with_capacity(joint_nodes.len());
    let mut stack = vec![roots[0]];
    while let Some(j) = stack.pop() {
        order.push(j);
        stack.extend((0..joint_nodes.len()).rev().filter(|&c| parents[c] == Some(j)));
    }
    Ok((order, parents))
}

impl SkinnedFigure {
    /// Builds the figure from an imported document: its first skinned mesh, or else a body
    /// of rigid meshes attached to joint nodes (each mesh moves with the nearest node above
    /// it that is a joint: a node without a mesh, or one with children).
    pub fn from_document(
        source: &str,
        doc: &gltf::Document,
        buffers: &[gltf::buffer::Data],
        images: &[gltf::image::Data],
    ) -> Result<SkinnedFigure> {
        let node_parents = node_parents(source, doc)?;
        let local: Vec<DMat4> = doc.nodes().map(|n| mat(n.transform().matrix())).collect();
        let node_globals = globals(&node_parents, &local);
        let get = |b: gltf::Buffer| buffers.get(b.index()).map(|d| &d.0[..]);
        let mut figure = SkinnedFigure {
            source: source.to_string(),
            joints: Vec::new(),
            positions: Vec::new(),
            uvs: Vec::new(),
            colors: Vec::new(),
            weights: Vec::new(),
            triangles: Vec::new(),
            notes: Vec::new(),
        };
        let mut groups = Vec::new();
        if let Some(node) = doc.nodes().find(|n| n.mesh().is_some() && n.skin().is_some()) {
            let (mesh, skin) = (node.mesh().expect("checked"), node.skin().expect("checked"));
            let joint_nodes: Vec<usize> = skin.joints().map(|j| j.index()).collect();
            if joint_nodes.is_empty() {
                return Err(err(source, "the skin has no joints"));
            }
            let ibms: Vec<DMat4> = match skin.reader(get).read_inverse_bind_matrices() {
                Some(it) => it.map(mat).collect(),
                None => vec![DMat4::IDENTITY; joint_nodes.len()],
            };
            if ibms.len() != joint_nodes.len() {
                return Err(err(
                    source,
                    format!("{} inverse bind matrices for {} joints", ibms.len(), joint_nodes.len()),
                ));
            }
            if ibms.iter().any(|m| !m.is_finite() || m.determinant().abs() < 1e-12) {
                return Err(err(source, "an inverse bind matrix is singular or not finite"));
            }
            let (order, parents) = order_joints(source, &joint_nodes, &node_parents, "the skin's joints")?;
            let root = order[0];
            // Bind pose: the root's current placement fixes C; every joint's bind transform
            // is C · IBM⁻¹, every bind vertex C · v.
            let mesh_to_world = node_globals[joint_nodes[root]] * ibms[root];
            if !mesh_to_world.is_finite() {
                return Err(err(source, "the skeleton's root transform is not finite"));
            }
            let new_index =
                figure.set_joints(doc, &joint_nodes, &order, &parents, |j| mesh_to_world * ibms[j].inverse());
            figure.read_mesh(
                source,
                &mesh,
                buffers,
                images,
                mesh_to_world,
                Influence::Skin(&new_index),
                &mut groups,
                0,
            )?;
        } else {
            // Rigid parts: joints are the nodes above any mesh (and meshes with children).
            let has_mesh: Vec<bool> = doc.nodes().map(|n| n.mesh().is_some()).collect();
            let mut is_joint = vec![false; has_mesh.len()];
            for (n, &m) in has_mesh.iter().enumerate() {
                if m {
                    let mut at = node_parents[n];
                    while let Some(p) = at {
                        is_joint[p] = true;
                        at = node_parents[p];
                    }
                }
            }
            for n in doc.nodes() {
                if n.mesh().is_some() && (n.children().len() > 0 || node_parents[n.index()].is_none()) {
                    is_joint[n.index()] = true;
                }
            }
            let joint_nodes: Vec<usize> = (0..is_joint.len()).filter(|&n| is_joint[n]).collect();
            if !has_mesh.contains(&true) || joint_nodes.is_empty() {
                return Err(err(
                    source,
                    "no skinned mesh, and no meshes attached to joint nodes (a body of rigid parts)",
                ));
            }
            let (order, parents) = order_joints(source, &joint_nodes, &node_parents, "the joint nodes")?;
            let new_index = figure.set_joints(doc, &joint_nodes, &order, &parents, |j| node_globals[joint_nodes[j]]);
            let joint_of_node: HashMap<usize, usize> =
                joint_nodes.iter().enumerate().map(|(i, &n)| (n, new_index[i])).collect();
            for node in doc.nodes() {
                let Some(mesh) = node.mesh() else { continue };
                let joint = if is_joint[node.index()] {
                    joint_of_node[&node.index()]
                } else {
                    let parent = node_parents[node.index()].expect("a mesh without children has a parent");
                    joint_of_node[&parent]
                };
                let group = node.index() as u32 + 1;
                let transform = node_globals[node.index()];
                figure.read_mesh(
                    source,
                    &mesh,
                    buffers,
                    images,
                    transform,
                    Influence::Rigid(joint as u16),
                    &mut groups,
                    group,
                )?;
            }
            figure.notes.push(format!("a body of rigid parts on {} joint nodes", joint_nodes.len()));
        }
        if figure.triangles.is_empty() {
            return Err(err(source, "the figure has no triangles"));
        }
        figure.weld(&groups);
        Ok(figure)
    }

    /// Stores the joints in `order` (parents first); returns each joint's new index.
    fn set_joints(
        &mut self,
        doc: &gltf::Document,
        joint_nodes: &[usize],
        order: &[usize],
        parents: &[Option<usize>],
        bind: impl Fn(usize) -> DMat4,
    ) -> Vec<usize> {
        let mut new_index = vec![usize::MAX; joint_nodes.len()];
        for (k, &j) in order.iter().enumerate() {
            new_index[j] = k;
        }
        self.joints = order
            .iter()
            .map(|&j| SkinJoint {
                name: doc.nodes().nth(joint_nodes[j]).and_then(|n| n.name().map(str::to_string)).unwrap_or_default(),
                node: joint_nodes[j],
                parent: parents[j].map(|p| new_index[p]),
                bind: bind(j),
            })
            .collect();
        new_index
    }

    /// Appends a mesh's triangle primitives, positions carried by `transform`, weighted by
    /// `influence`; `group` keeps rigid parts apart when welding.
    #[allow(clippy::too_many_arguments)]
    fn read_mesh(
        &mut self,
        source: &str,
        mesh: &gltf::Mesh<'_>,
        buffers: &[gltf::buffer::Data],
        images: &[gltf::image::Data],
        transform: DMat4,
        influence: Influence,
        groups: &mut Vec<u32>,
        group: u32,
    ) -> Result<()> {
        let joint_count = self.joints.len();
        for prim in mesh.primitives() {
            if prim.mode() != gltf::mesh::Mode::Triangles {
                self.notes.push(format!("skipped a primitive drawn as {:?}", prim.mode()));
                continue;
            }
            let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
            let pos: Vec<[f32; 3]> =
                reader.read_positions().ok_or_else(|| err(source, "a primitive has no POSITION"))?.collect();
            let n = pos.len();
            let uv: Vec<[f32; 2]> =
                reader.read_tex_coords(0).map(|t| t.into_f32().collect()).unwrap_or_else(|| vec![[0.0; 2]; n]);
            let (js, ws): (Vec<[u16; 4]>, Vec<[f32; 4]>) = match influence {
                Influence::Skin(_) => (
                    reader
                        .read_joints(0)
                        .ok_or_else(|| err(source, "a skinned primitive has no JOINTS_0"))?
                        .into_u16()
                        .collect(),
                    reader
                        .read_weights(0)
                        .ok_or_else(|| err(source, "a skinned primitive has no WEIGHTS_0"))?
                        .into_f32()
                        .collect(),
                ),
                Influence::Rigid(_) => (vec![[0; 4]; n], vec![[1.0, 0.0, 0.0, 0.0]; n]),
            };
            if uv.len() != n || js.len() != n || ws.len() != n {
                return Err(err(source, "a primitive's attributes have different counts"));
            }
            let pbr = prim.material().pbr_metallic_roughness();
            let factor = DVec4::from_array(pbr.base_color_factor().map(f64::from));
            let image = pbr.base_color_texture().and_then(|t| images.get(t.texture().source().index()));
            if pbr.base_color_texture().is_some() && image.is_none() {
                self.notes.push("the base-colour texture's image is missing; using the base colour".into());
            }
            let base = self.positions.len() as u32;
            for i in 0..n {
                let p = transform.transform_point3(DVec3::from_array(pos[i].map(f64::from)));
                if !p.is_finite() {
                    return Err(err(source, format!("vertex {i} has a non-finite position")));
                }
                let t = DVec2::from_array(uv[i].map(f64::from));
                if !t.is_finite() {
                    return Err(err(source, format!("vertex {i} has a non-finite UV")));
                }
                let tex = image.and_then(|img| sample(img, t));
                if image.is_some() && tex.is_none() && i == 0 {
                    self.notes
                        .push("the base-colour texture's pixel format is not 8-bit; using the base colour".into());
                }
                // Normalise the weights first; indices must name joints of the skin.
                let mut w = [(0u16, 0f32); 4];
                let mut sum = 0.0f32;
                for k in 0..4 {
                    let wk = ws[i][k];
                    if !wk.is_finite() || wk < 0.0 {
                        return Err(err(source, format!("vertex {i} has a bad skin weight {wk}")));
                    }
                    let j = match influence {
                        Influence::Rigid(j) => j,
                        Influence::Skin(new_index) => {
                            if wk > 0.0 && js[i][k] as usize >= joint_count {
                                return Err(err(
                                    source,
                                    format!(
                                        "vertex {i} is weighted to joint {} of a {joint_count}-joint skin",
                                        js[i][k]
                                    ),
                                ));
                            }
                            if wk > 0.0 { new_index[js[i][k] as usize] as u16 } else { 0 }
                        }
                    };
                    w[k] = (j, wk);
                    sum += wk;
                }
                if sum <= 0.0 {
                    return Err(err(source, format!("vertex {i} has no skin weight")));
                }
                w.iter_mut().for_each(|x| x.1 /= sum);
                self.positions.push(p);
                self.uvs.push(t);
                self.colors.push(factor * tex.unwrap_or(DVec4::ONE));
                self.weights.push(w);
                groups.push(group);
            }
            let idx: Vec<u32> = match reader.read_indices() {
                Some(i) => i.into_u32().collect(),
                None => (0..n as u32).collect(),
            };
            if !idx.len().is_multiple_of(3) {
                return Err(err(source, format!("{} indices is not a whole number of triangles", idx.len())));
            }
            if let Some(bad) = idx.iter().find(|&&i| i as usize >= n) {
                return Err(err(source, format!("index {bad} is past the primitive's {n} vertices")));
            }
            self.triangles.extend(idx.chunks_exact(3).map(|t| [t[0] + base, t[1] + base, t[2] + base]));
        }
        Ok(())
    }

    /// Merges vertices at the same position (UV seams split them in the file) and drops
    /// triangles that collapse; the weld keeps the first copy's UV and weights and averages the colours.
    fn weld(&mut self, groups: &[u32]) {
        let scale = self.positions.iter().fold(0.0f64, |m, p| m.max(p.abs().max_element())).max(1e-9);
        let q = |p: DVec3, g: u32| {
            let v = (p / (scale * 1e-7)).round().as_i64vec3();
            [v.x, v.y, v.z, i64::from(g)]
        };
        let mut first: HashMap<[i64; 4], u32> = HashMap::new();
        let mut remap = vec![0u32; self.positions.len()];
        let mut keep = Vec::new();
        for (i, &p) in self.positions.iter().enumerate() {
            let k = *first.entry(q(p, groups.get(i).copied().unwrap_or(0))).or_insert_with(|| {
                keep.push(i);
                (keep.len() - 1) as u32
            });
            remap[i] = k;
        }
        let before = self.positions.len();
        // Colour: the mean over the merged copies (the texture seen from both sides of a
        // UV seam), so one island's padding does not decide it alone.
        let mut color_sum = vec![(DVec4::ZERO, 0.0); keep.len()];
        for (i, &k) in remap.iter().enumerate() {
            color_sum[k as usize].0 += self.colors[i];
            color_sum[k as usize].1 += 1.0;
        }
        self.positions = keep.iter().map(|&i| self.positions[i]).collect();
        self.uvs = keep.iter().map(|&i| self.uvs[i]).collect();
        self.colors = color_sum.iter().map(|(c, n)| *c / *n).collect();
        self.weights = keep.iter().map(|&i| self.weights[i]).collect();
        let tris = self.triangles.len();
        let mut seen = std::collections::HashSet::new();
        self.triangles = self
            .triangles
            .iter()
            .map(|t| t.map(|v| remap[v as usize]))
            .filter(|t| t[0] != t[1] && t[1] != t[2] && t[2] != t[0])
            .filter(|t| {
                // A triangle listed twice (either winding) would make its edges non-manifold.
                let mut k = *t;
                k.sort_unstable();
                seen.insert(k)
            })
            .collect();
        if before != self.positions.len() {
            self.notes.push(format!("welded {before} vertices into {} (UV seams)", self.positions.len()));
        }
        if tris != self.triangles.len() {
            self.notes.push(format!("dropped {} collapsed or repeated triangles", tris - self.triangles.len()));
        }
    }
}
