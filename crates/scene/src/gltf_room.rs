//! A room assembled from glTF pieces by a layout file (JSON), e.g. the Kenney furniture kit in
//! `../shared/assets/room/`. Pieces keep their node transforms and material colours.
//!
//! Layout: `{ "assets": "<dir, relative to the layout file>", "participants": 4,
//! "pieces": [{ "file": "tableRound.glb", "position": [x, y, z], "yaw_degrees": 0, "scale": 1,
//! "repeat": [nx, nz], "spacing": [dx, dz], "shadow": true }] }` (`repeat` tiles a piece, for
//! floors and walls; `shadow: false` for pieces that should not block the key light).

use crate::mesh::{Mesh, Vertex};
use crate::room::seats;
use crate::scene::{Material, Scene};
use glam::{Mat4, Quat, Vec3};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Why a room could not be assembled.
#[derive(Debug, thiserror::Error)]
pub enum RoomError {
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The layout is not valid JSON of the expected shape.
    #[error("room layout {path}: {message}")]
    Layout {
        /// The layout file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A glTF piece is unreadable or unusable.
    #[error("glTF piece {path}: {message}")]
    Gltf {
        /// The piece.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LayoutFile {
    assets: String,
    #[serde(default = "default_participants")]
    participants: usize,
    pieces: Vec<PieceSpec>,
}

fn default_participants() -> usize {
    4
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PieceSpec {
    file: String,
    #[serde(default)]
    position: [f32; 3],
    #[serde(default)]
    yaw_degrees: f32,
    #[serde(default = "one")]
    scale: f32,
    #[serde(default)]
    repeat: Option<[u32; 2]>,
    #[serde(default)]
    spacing: Option<[f32; 2]>,
    /// Whether it casts shadows from the key light (turn off for walls and floors: the key
    /// light stands for the room's own lights).
    #[serde(default = "yes")]
    shadow: bool,
}

fn yes() -> bool {
    true
}

fn one() -> f32 {
    1.0
}

/// One mesh of a glTF piece: the triangles (node transforms applied, wound
/// counter-clockwise seen from the front), the material's base colour and whether it is
/// double-sided.
#[derive(Debug, Clone)]
pub struct Piece {
    /// The triangles.
    pub mesh: Mesh,
    /// Linear RGBA base colour factor.
    pub color: [f32; 4],
    /// The material's `doubleSided` (drawn without back-face culling).
    pub double_sided: bool,
}

/// Loads one glTF/GLB piece as meshes with their materials' colours and sidedness.
pub fn load_piece(path: &Path) -> Result<Vec<Piece>, RoomError> {
    let err = |message: String| RoomError::Gltf { path: path.to_path_buf(), message };
    let (doc, buffers, _) = gltf::import(path).map_err(|e| err(e.to_string()))?;
    let scene = doc.default_scene().or_else(|| doc.scenes().next()).ok_or_else(|| err("no scene".into()))?;
    let mut out = Vec::new();
    let mut stack: Vec<(gltf::Node, Mat4)> = scene.nodes().map(|n| (n, Mat4::IDENTITY)).collect();
    while let Some((node, parent)) = stack.pop() {
        let m = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if !m.is_finite() {
            return Err(err(format!("node {} has a non-finite transform", node.index())));
        }
        if let Some(mesh) = node.mesh() {
            for prim in mesh.primitives() {
                if prim.mode() != gltf::mesh::Mode::Triangles {
                    continue;
                }
                let r = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
                let positions: Vec<[f32; 3]> =
                    r.read_positions().ok_or_else(|| err("a primitive has no positions".into()))?.collect();
                let indices: Vec<u32> = match r.read_indices() {
                    Some(i) => i.into_u32().collect(),
                    None => (0..positions.len() as u32).collect(),
                };
                if indices.iter().any(|&i| i as usize >= positions.len()) || !indices.len().is_multiple_of(3) {
                    return Err(err("indices out of range".into()));
                }
                let normals: Vec<[f32; 3]> = match r.read_normals() {
                    Some(n) => n.collect(),
                    None => {
                        let mut acc = vec![Vec3::ZERO; positions.len()];
                        for t in indices.chunks(3) {
                            let [a, b, c] = [t[0], t[1], t[2]].map(|i| Vec3::from(positions[i as usize]));
                            let n = (b - a).cross(c - a);
                            for &i in t {
                                acc[i as usize] += n;
                            }
                        }
                        acc.into_iter().map(|n| n.normalize_or(Vec3::Y).to_array()).collect()
                    }
                };
                let color = prim.material().pbr_metallic_roughness().base_color_factor();
                let nm = m.inverse().transpose();
                let vertices = positions
                    .iter()
                    .zip(&normals)
                    .map(|(p, n)| Vertex {
                        position: m.transform_point3(Vec3::from(*p)).to_array(),
                        normal: nm.transform_vector3(Vec3::from(*n)).normalize_or(Vec3::Y).to_array(),
                        uv: [0.0, 0.0],
                        color: [1.0; 4],
                    })
                    .collect();
                // A mirroring transform turns the winding (glTF: a negative determinant means
                // clockwise front faces); turn it back so back-face culling sees the front.
                let mut indices = indices;
                if m.determinant() < 0.0 {
                    for t in indices.chunks_exact_mut(3) {
                        t.swap(1, 2);
                    }
                }
                let double_sided = prim.material().double_sided();
                out.push(Piece { mesh: Mesh { vertices, indices }, color, double_sided });
            }
        }
        stack.extend(node.children().map(|c| (c, m)));
    }
    if out.is_empty() {
        return Err(err("no triangle meshes".into()));
    }
    Ok(out)
}

/// Assembles the room described by `layout` (a JSON file).
pub fn load_room(layout: &Path) -> Result<Scene, RoomError> {
    let text =
        std::fs::read_to_string(layout).map_err(|source| RoomError::Io { path: layout.to_path_buf(), source })?;
    let spec: LayoutFile = serde_json::from_str(&text)
        .map_err(|e| RoomError::Layout { path: layout.to_path_buf(), message: e.to_string() })?;
    let dir = layout.parent().unwrap_or(Path::new(".")).join(&spec.assets);
    let mut scene = Scene::default();
    let mut cache: BTreeMap<String, Vec<(usize, usize)>> = BTreeMap::new();
    for p in &spec.pieces {
        let valid = p.scale.is_finite()
            && p.scale > 0.0
            && p.position.iter().all(|v| v.is_finite())
            && p.yaw_degrees.is_finite();
        if !valid {
            return Err(RoomError::Layout {
                path: layout.to_path_buf(),
                message: format!("piece {}: bad position, yaw or scale", p.file),
            });
        }
        if !cache.contains_key(&p.file) {
            let parts = load_piece(&dir.join(&p.file))?;
            let ids = parts
                .into_iter()
                .map(|piece| {
                    let m = scene.add_material(Material {
                        base_color: glam::Vec4::from_array(piece.color),
                        roughness: 0.8,
                        double_sided: piece.double_sided,
                        ..Material::matte(&p.file, Vec3::ONE)
                    });
                    (scene.add_mesh(piece.mesh), m)
                })
                .collect();
            cache.insert(p.file.clone(), ids);
        }
        let [nx, nz] = p.repeat.unwrap_or([1, 1]);
        let [dx, dz] = p.spacing.unwrap_or([1.0, 1.0]);
        for i in 0..nx.min(256) {
            for k in 0..nz.min(256) {
                let at = Vec3::from(p.position) + Vec3::new(i as f32 * dx, 0.0, k as f32 * dz);
                let t = Mat4::from_scale_rotation_translation(
                    Vec3::splat(p.scale),
                    Quat::from_rotation_y(p.yaw_degrees.to_radians()),
                    at,
                );
                for &(mesh, mat) in &cache[&p.file] {
                    if p.shadow { scene.place(mesh, mat, t) } else { scene.place_unshadowed(mesh, mat, t) }
                }
            }
        }
    }
    scene.seats = seats(spec.participants.clamp(1, 16));
    Ok(scene)
}
