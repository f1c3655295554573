//! The room layer: the static part of the scene (everything never replaced — the room,
//! its furniture, the name cards) rendered once per eye and kept while the view stays put,
//! so a frame of a meeting draws only the participants and the room's pixels their
//! shadows may fall on.
//!
//! The layer is lit with the static casters' shadow map alone. A participant changes the
//! colour of a room pixel only through the shadow map: where its shadow-map texels lie
//! in front of the pixel's surface, within the pixel's filter footprint. Those pixels are
//! shaded again each frame by the exact lit shader (`fs_relit*` in `shaders/lit.wgsl`,
//! blended in with alpha 1, or 0 elsewhere): the room's triangles the changing casters'
//! shadows can reach, each whole, inside the screen tiles where they can be reached and
//! seen ([`crate::relit`]), and tested per fragment against the casters' boxes in
//! shadow-map space ([`ReceiversUniform`]); every other pixel keeps the layer's colour,
//! which is what the full frame would give it. (`SceneRenderer` draws a frame directly
//! instead when those tiles cover most of the image: drawing the room again there costs
//! about what drawing it does.)

use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Vec3};

/// The most caster boxes the relit shader tests; more casters are merged into the last.
pub const MAX_RECEIVER_BOXES: usize = 16;

/// The shadow casters that change from frame to frame, as boxes in the key light's
/// shadow-map space (u, v from the top left, and depth), for the relit shader's test.
/// WGSL twin: `Receivers` in `shaders/lit.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct ReceiversUniform {
    /// `x`: number of boxes in use.
    pub count: [u32; 4],
    /// Per box: least u, least v, nearest depth (w unused).
    pub lo: [[f32; 4]; MAX_RECEIVER_BOXES],
    /// Per box: greatest u, greatest v (z, w unused).
    pub hi: [[f32; 4]; MAX_RECEIVER_BOXES],
}
const _: () = assert!(std::mem::size_of::<ReceiversUniform>() == 528);

/// An axis-aligned box.
pub type Bounds = (Vec3, Vec3);

/// The eight corners of a box.
pub fn corners((lo, hi): Bounds) -> [Vec3; 8] {
    std::array::from_fn(|k| {
        Vec3::new(
            if k & 1 == 0 { lo.x } else { hi.x },
            if k & 2 == 0 { lo.y } else { hi.y },
            if k & 4 == 0 { lo.z } else { hi.z },
        )
    })
}

/// The bounds of `points` (none when there are none).
pub fn bounds_of(points: impl IntoIterator<Item = Vec3>) -> Option<Bounds> {
    points.into_iter().fold(None, |b, p| Some(b.map_or((p, p), |(lo, hi): Bounds| (lo.min(p), hi.max(p)))))
}

/// The world bounds of `bounds` (model space) placed by `transform`.
pub fn transformed(bounds: Bounds, transform: Mat4) -> Bounds {
    bounds_of(corners(bounds).map(|p| transform.transform_point3(p))).unwrap_or(bounds)
}

/// The largest factor by which `transform` scales a length (its longest axis).
pub fn largest_scale(transform: Mat4) -> f32 {
    [transform.x_axis, transform.y_axis, transform.z_axis].iter().map(|a| a.truncate().length()).fold(0.0, f32::max)
}

/// A box in shadow-map space: `[u_lo, v_lo, depth_lo]` and `[u_hi, v_hi]`, of a caster's
/// world bounds under the light's `light_view_proj`, grown by `margin` in u and v.
pub fn light_box(bounds: Bounds, light_view_proj: Mat4, margin: f32) -> ([f32; 3], [f32; 2]) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 2];
    for p in corners(bounds) {
        let c = light_view_proj * p.extend(1.0);
        let ndc = c.truncate() / c.w;
        let (u, v) = (ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5);
        lo = [lo[0].min(u), lo[1].min(v), lo[2].min(ndc.z)];
        hi = [hi[0].max(u), hi[1].max(v)];
    }
    ([lo[0] - margin, lo[1] - margin, lo[2]], [hi[0] + margin, hi[1] + margin])
}

/// The boxes of `casters` for the relit shader (merged into the last when there are more
/// than [`MAX_RECEIVER_BOXES`]).
pub fn receivers(casters: &[Bounds], light_view_proj: Mat4, margin: f32) -> ReceiversUniform {
    let mut u = ReceiversUniform::zeroed();
    for (k, &b) in casters.iter().enumerate() {
        let (lo, hi) = light_box(b, light_view_proj, margin);
        let slot = k.min(MAX_RECEIVER_BOXES - 1);
        if k > slot {
            let (l, h) = (&mut u.lo[slot], &mut u.hi[slot]);
            *l = [l[0].min(lo[0]), l[1].min(lo[1]), l[2].min(lo[2]), 0.0];
            *h = [h[0].max(hi[0]), h[1].max(hi[1]), 0.0, 0.0];
        } else {
            u.lo[slot] = [lo[0], lo[1], lo[2], 0.0];
            u.hi[slot] = [hi[0], hi[1], 0.0, 0.0];
        }
    }
    u.count[0] = casters.len().min(MAX_RECEIVER_BOXES) as u32;
    u
}

/// What a cached layer was rendered for: each eye's view uniform, the image size, the
/// background and the set of static meshes. The layer is reused only for an equal key.
#[derive(Debug, Clone, PartialEq)]
pub struct LayerKey {
    /// The eyes' view uniforms, as bytes.
    pub views: Vec<u8>,
    /// Eye image size.
    pub size: (u32, u32),
    /// Background colour.
    pub clear: [u64; 4],
    /// Counts the changes of the static set (a mesh replaced for the first time).
    pub statics: u64,
}

/// Per eye, the multisampled colour and depth of the static scene.
pub struct RoomLayer {
    /// Colour, per eye slot.
    pub colour: [wgpu::Texture; 2],
    /// Depth, per eye slot.
    pub depth: [wgpu::Texture; 2],
    /// What the textures hold (none until drawn).
    pub key: Option<LayerKey>,
    /// Per eye slot, the farthest depth of each screen tile of `depth`
    /// ([`crate::tile_depth`]; none until read back after the layer is drawn).
    pub farthest: Option<Vec<std::sync::Arc<[f32]>>>,
}

impl RoomLayer {
    /// Textures for eyes of `w × h`.
    pub fn new(
        d: &wgpu::Device,
        w: u32,
        h: u32,
        samples: u32,
        colour: wgpu::TextureFormat,
        depth: wgpu::TextureFormat,
    ) -> Self {
        // (The depths are read by the tiles' farthest-depth pass too.)
        let usage = wgpu::TextureUsages::RENDER_ATTACHMENT
            | wgpu::TextureUsages::COPY_SRC
            | wgpu::TextureUsages::TEXTURE_BINDING;
        let tex = |label, format| crate::render::image_texture(d, label, (w, h), samples, format, usage);
        RoomLayer {
            colour: [tex("room layer colour", colour), tex("room layer colour", colour)],
            depth: [tex("room layer depth", depth), tex("room layer depth", depth)],
            key: None,
            farthest: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vistel_scene::CameraPose;

    /// The shader's boxes hold the caster's corners in shadow-map space, grown by the
    /// margin; casters beyond the uniform's capacity are merged into its last box.
    #[test]
    fn caster_boxes_hold_their_corners() {
        let light = vistel_scene::orthographic(-3.0, 3.0, -3.0, 3.0, 0.01, 12.0)
            * CameraPose::look_at(Vec3::new(-2.0, 4.0, 2.0), Vec3::ZERO).view_matrix();
        let casters: Vec<Bounds> = (0..20)
            .map(|k| {
                let c = Vec3::new(k as f32 * 0.1 - 1.0, 0.5, 0.2 * (k % 3) as f32);
                (c - Vec3::splat(0.2), c + Vec3::splat(0.2))
            })
            .collect();
        let u = receivers(&casters, light, 0.01);
        assert_eq!(u.count[0] as usize, MAX_RECEIVER_BOXES);
        for (k, &b) in casters.iter().enumerate() {
            let slot = k.min(MAX_RECEIVER_BOXES - 1);
            for p in corners(b) {
                let c = light * p.extend(1.0);
                let (x, y, z) = (c.x / c.w * 0.5 + 0.5, 0.5 - c.y / c.w * 0.5, c.z / c.w);
                let (lo, hi) = (u.lo[slot], u.hi[slot]);
                assert!(x >= lo[0] + 0.01 - 1e-5 && x <= hi[0] - 0.01 + 1e-5, "u of caster {k}");
                assert!(y >= lo[1] + 0.01 - 1e-5 && y <= hi[1] - 0.01 + 1e-5, "v of caster {k}");
                assert!(z >= lo[2] - 1e-6, "depth of caster {k}");
            }
        }
    }
}
