//! # vistel-raytrace — the reference ray tracer
//!
//! Renders the exact implicit surface (paper §4: the field along each ray solved piece by
//! piece) for any camera of `vistel-scene`, with the rasterizer's lighting model and exact
//! shadow rays towards the key light. It is the paper's own renderer and the independent
//! reference the polygonized, rasterized avatar is compared with.

use glam::{DVec3, Mat4, Vec3, Vec4};
use rayon::prelude::*;
use vistel_avatar::PosedBody;
use vistel_field::{Aabb, ImplicitObject, SurfaceHit};
use vistel_scene::{EyeView, Lighting};

/// Something the ray tracer can render.
pub trait Traceable: Sync {
    /// Box holding every surface.
    fn bounds(&self) -> Aabb;
    /// Nearest hit within `tmax` and the linear albedo there.
    fn hit(&self, o: DVec3, d: DVec3, tmax: f64) -> Option<(SurfaceHit, DVec3)>;
}

impl Traceable for ImplicitObject {
    fn bounds(&self) -> Aabb {
        ImplicitObject::bounds(self)
    }
    fn hit(&self, o: DVec3, d: DVec3, tmax: f64) -> Option<(SurfaceHit, DVec3)> {
        self.intersect_ray(o, d, 0.0, tmax).map(|h| (h, self.attributes(h.point).color.truncate()))
    }
}

impl Traceable for PosedBody {
    fn bounds(&self) -> Aabb {
        self.objects().objects().iter().fold(Aabb::EMPTY, |b, o| b.union(o.bounds()))
    }
    fn hit(&self, o: DVec3, d: DVec3, tmax: f64) -> Option<(SurfaceHit, DVec3)> {
        self.intersect_ray(o, d, tmax).map(|(i, h)| (h, self.attributes(i, h.point).color.truncate()))
    }
}

impl<T: Traceable + Send> Traceable for [T] {
    fn bounds(&self) -> Aabb {
        self.iter().fold(Aabb::EMPTY, |b, t| b.union(t.bounds()))
    }
    fn hit(&self, o: DVec3, d: DVec3, tmax: f64) -> Option<(SurfaceHit, DVec3)> {
        self.iter().filter_map(|t| t.hit(o, d, tmax)).min_by(|a, b| a.0.t.total_cmp(&b.0.t))
    }
}

/// A traced image: sRGB RGBA8 pixels and the coverage mask.
#[derive(Debug, Clone, PartialEq)]
pub struct Traced {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width · height · 4` sRGB bytes.
    pub rgba: Vec<u8>,
    /// True where a ray hit a surface.
    pub mask: Vec<bool>,
}

fn srgb(c: f64) -> u8 {
    let c = c.clamp(0.0, 1.0);
    let s = if c <= 0.003_130_8 { 12.92 * c } else { 1.055 * c.powf(1.0 / 2.4) - 0.055 };
    (s * 255.0).round() as u8
}

/// The world-space ray through the centre of pixel `(x, y)`.
pub fn pixel_ray(inv_view_proj: Mat4, x: u32, y: u32, width: u32, height: u32) -> (DVec3, DVec3) {
    let ndc_x = (x as f32 + 0.5) / width as f32 * 2.0 - 1.0;
    let ndc_y = 1.0 - (y as f32 + 0.5) / height as f32 * 2.0;
    let near = inv_view_proj * Vec4::new(ndc_x, ndc_y, 0.0, 1.0);
    let far = inv_view_proj * Vec4::new(ndc_x, ndc_y, 1.0, 1.0);
    let (n, f) = ((near.truncate() / near.w).as_dvec3(), (far.truncate() / far.w).as_dvec3());
    (n, (f - n).normalize())
}

/// Traces `subject` through `eye` at `width × height`, lit like the rasterizer (key light
/// with exact shadow rays, fill, hemispherical ambient, Blinn–Phong with `roughness`),
/// over `background` (linear RGB).
pub fn trace(
    subject: &dyn Traceable,
    eye: &EyeView,
    width: u32,
    height: u32,
    light: &Lighting,
    roughness: f64,
    background: Vec3,
) -> Traced {
    let inv = eye.view_projection().inverse();
    let tmax = 1e3;
    let key = light.key_direction.as_dvec3().normalize();
    let fill = light.fill_direction.as_dvec3().normalize();
    let mut rgba = vec![0u8; (width * height * 4) as usize];
    let mut mask = vec![false; (width * height) as usize];
    rgba.par_chunks_mut((width * 4) as usize).zip(mask.par_chunks_mut(width as usize)).enumerate().for_each(
        |(y, (row, mrow))| {
            for x in 0..width as usize {
                let (o, d) = pixel_ray(inv, x as u32, y as u32, width, height);
                let c = match subject.hit(o, d, tmax) {
                    Some((h, albedo)) => {
                        mrow[x] = true;
                        let n = if h.normal.dot(d) > 0.0 { -h.normal } else { h.normal };
                        let shadow_origin = h.point + n * 2e-3;
                        let lit = if subject.hit(shadow_origin, key, tmax).is_some() { 0.0 } else { 1.0 };
                        let kd = n.dot(key).max(0.0) * lit;
                        let fd = n.dot(fill).max(0.0);
                        let ambient =
                            light.ground_ambient.as_dvec3().lerp(light.sky_ambient.as_dvec3(), 0.5 + 0.5 * n.y);
                        let r = roughness.clamp(0.05, 1.0);
                        let shininess = 2.0 / (r * r * r) + 1.0;
                        let hv = (key - d).normalize();
                        // No highlight on the side turned away from the light (as `lit.wgsl`).
                        let facing = if n.dot(key) > 0.0 { 1.0 } else { 0.0 };
                        let spec = n.dot(hv).max(0.0).powf(shininess) * (1.0 - r) * 0.5 * lit * facing;
                        albedo * (ambient + light.key_color.as_dvec3() * kd + light.fill_color.as_dvec3() * fd)
                            + light.key_color.as_dvec3() * spec
                    }
                    None => background.as_dvec3(),
                };
                for k in 0..3 {
                    row[x * 4 + k] = srgb(c[k]);
                }
                row[x * 4 + 3] = 255;
            }
        },
    );
    Traced { width, height, rgba, mask }
}
