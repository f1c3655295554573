//! A renderable scene: meshes, materials, textures, placed instances, seats and lighting.

use crate::mesh::Mesh;
use glam::{Mat4, Vec3, Vec4};

/// An sRGB RGBA8 texture.
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    /// Name for debugging.
    pub name: String,
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// `width · height · 4` bytes, sRGB encoded, row-major from the top.
    pub rgba: Vec<u8>,
}

impl Texture {
    /// A texture from a function of `(u, v) ∈ [0,1)²` returning linear RGB in `[0, 1]`.
    pub fn procedural(name: &str, width: u32, height: u32, f: impl Fn(f32, f32) -> Vec3) -> Self {
        let mut rgba = Vec::with_capacity((width * height * 4) as usize);
        for y in 0..height {
            for x in 0..width {
                let c = f((x as f32 + 0.5) / width as f32, (y as f32 + 0.5) / height as f32);
                for k in 0..3 {
                    rgba.push((linear_to_srgb(c[k].clamp(0.0, 1.0)) * 255.0).round() as u8);
                }
                rgba.push(255);
            }
        }
        Texture { name: name.into(), width, height, rgba }
    }

    /// A 1×1 white texture (for untextured materials).
    pub fn white() -> Self {
        Texture { name: "white".into(), width: 1, height: 1, rgba: vec![255; 4] }
    }
}

/// sRGB transfer function.
pub fn linear_to_srgb(c: f32) -> f32 {
    if c <= 0.003_130_8 { 12.92 * c } else { 1.055 * c.powf(1.0 / 2.4) - 0.055 }
}

/// A surface material.
#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    /// Name for debugging.
    pub name: String,
    /// Linear base colour multiplied with the texture and vertex colour.
    pub base_color: Vec4,
    /// Index into [`Scene::textures`], if textured.
    pub texture: Option<usize>,
    /// 0 (mirror-like) … 1 (matte).
    pub roughness: f32,
    /// Emitted linear radiance (lamp shades, the window).
    pub emissive: Vec3,
    /// Drawn from both sides (glTF's `doubleSided`). Otherwise back faces are culled: the
    /// project's own meshes are closed, or one-sided surfaces seen from their front (the
    /// walls from inside).
    pub double_sided: bool,
    /// Its texture filtered anisotropically (a floor, seen at grazing angles). On a software
    /// rasterizer that filtering is a large share of a pixel's cost, so only the materials
    /// that need it ask for it.
    pub anisotropic: bool,
}

impl Material {
    /// A matte untextured material.
    pub fn matte(name: &str, color: Vec3) -> Self {
        Material {
            name: name.into(),
            base_color: color.extend(1.0),
            texture: None,
            roughness: 0.9,
            emissive: Vec3::ZERO,
            double_sided: false,
            anisotropic: false,
        }
    }
}

/// A mesh placed in the scene with a material.
#[derive(Debug, Clone, PartialEq)]
pub struct Instance {
    /// Index into [`Scene::meshes`].
    pub mesh: usize,
    /// Index into [`Scene::materials`].
    pub material: usize,
    /// Model → world.
    pub transform: Mat4,
    /// Whether it casts shadows from the key light.
    pub casts_shadow: bool,
}

/// Where a participant sits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seat {
    /// Position of the hips on the chair, world space.
    pub hips: Vec3,
    /// Horizontal unit direction the participant faces (towards the table's centre).
    pub facing: Vec3,
}

/// Light sources: a directional key light that casts shadows, a fill light and ambient.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Unit direction *towards* the key light.
    pub key_direction: Vec3,
    /// Key light linear radiance.
    pub key_color: Vec3,
    /// Unit direction towards the fill light.
    pub fill_direction: Vec3,
    /// Fill light radiance.
    pub fill_color: Vec3,
    /// Ambient light from above.
    pub sky_ambient: Vec3,
    /// Ambient light from below.
    pub ground_ambient: Vec3,
}

impl Default for Lighting {
    fn default() -> Self {
        Lighting {
            key_direction: Vec3::new(-0.45, 0.8, 0.4).normalize(),
            key_color: Vec3::new(1.0, 0.95, 0.88) * 1.25,
            fill_direction: Vec3::new(0.6, 0.4, -0.7).normalize(),
            fill_color: Vec3::new(0.55, 0.62, 0.75) * 0.45,
            sky_ambient: Vec3::new(0.30, 0.32, 0.36),
            ground_ambient: Vec3::new(0.16, 0.13, 0.11),
        }
    }
}

/// Everything the renderer draws.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    /// Meshes (model space).
    pub meshes: Vec<Mesh>,
    /// Materials.
    pub materials: Vec<Material>,
    /// Textures.
    pub textures: Vec<Texture>,
    /// Placed meshes.
    pub instances: Vec<Instance>,
    /// Seats for participants.
    pub seats: Vec<Seat>,
    /// Lights.
    pub lighting: Lighting,
}

impl Scene {
    /// Adds a mesh; returns its index.
    pub fn add_mesh(&mut self, m: Mesh) -> usize {
        self.meshes.push(m);
        self.meshes.len() - 1
    }

    /// Adds a material; returns its index.
    pub fn add_material(&mut self, m: Material) -> usize {
        self.materials.push(m);
        self.materials.len() - 1
    }

    /// Adds a texture; returns its index.
    pub fn add_texture(&mut self, t: Texture) -> usize {
        self.textures.push(t);
        self.textures.len() - 1
    }

    /// Places `mesh` with `material`.
    pub fn place(&mut self, mesh: usize, material: usize, transform: Mat4) {
        self.instances.push(Instance { mesh, material, transform, casts_shadow: true });
    }

    /// Places `mesh` with `material` without casting shadows (walls, floor and ceiling: the
    /// key light stands for the room's lights and the window, inside the shell).
    pub fn place_unshadowed(&mut self, mesh: usize, material: usize, transform: Mat4) {
        self.instances.push(Instance { mesh, material, transform, casts_shadow: false });
    }

    /// World-space bounds of all instances.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        self.instances
            .iter()
            .filter_map(|i| {
                let (lo, hi) = self.meshes.get(i.mesh)?.bounds()?;
                let corners = (0..8).map(|k| {
                    Vec3::new(
                        if k & 1 == 0 { lo.x } else { hi.x },
                        if k & 2 == 0 { lo.y } else { hi.y },
                        if k & 4 == 0 { lo.z } else { hi.z },
                    )
                });
                corners
                    .map(|c| i.transform.transform_point3(c))
                    .fold(None, |acc: Option<(Vec3, Vec3)>, p| Some(acc.map_or((p, p), |(a, b)| (a.min(p), b.max(p)))))
            })
            .reduce(|(a, b), (c, d)| (a.min(c), b.max(d)))
    }

    /// Total triangles drawn.
    pub fn triangle_count(&self) -> usize {
        self.instances.iter().filter_map(|i| self.meshes.get(i.mesh)).map(Mesh::triangle_count).sum()
    }
}
