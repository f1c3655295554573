//! The room layer: the static part of the scene (everything never replaced — the room,
//! its furniture, the name cards) rendered once per eye and kept while the view stays put,
//! so a frame of a meeting draws only the participants and the room's pixels their
//! shadows may fall on.
//!
//! The layer is lit with the static casters' shadow map alone. A participant changes the
//! colour of a room pixel only through the shadow map: where its shadow-map texels lie
//! in front of the pixel's surface, within the pixel's filter footprint. Those pixels are
//! shaded again each frame by the exact lit shader (`fs_relit*` in `shaders/lit.wgsl`,
//! blended in with alpha 1, or 0 elsewhere), limited on the screen by a scissor rectangle
//! ([`receiver_rect`] of a [`sweep`]: the casters' bounds swept away from the key light
//! until they leave the room's bounds) and per fragment by the casters' boxes in
//! shadow-map space ([`ReceiversUniform`]); every other pixel keeps the layer's colour,
//! which is what the full frame would give it. (`SceneRenderer` draws a frame directly
//! instead when the rectangles cover most of the image: drawing the room again there
//! costs about what drawing it does.)

use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Vec3, Vec4};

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

/// Pixels of an eye image: `x, y, width, height` from the top left.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelRect {
    /// Left column.
    pub x: u32,
    /// Top row.
    pub y: u32,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
}

impl PixelRect {
    /// The smallest rectangle holding both.
    pub fn union(self, o: PixelRect) -> PixelRect {
        let (x, y) = (self.x.min(o.x), self.y.min(o.y));
        let (r, b) = ((self.x + self.width).max(o.x + o.width), (self.y + self.height).max(o.y + o.height));
        PixelRect { x, y, width: r - x, height: b - y }
    }

    /// Its area in pixels.
    pub fn area(self) -> u64 {
        self.width as u64 * self.height as u64
    }
}

/// The region a caster inside `caster` can shade by its shadow: the caster's bounds grown
/// by `margin` (metres: the shadow filter's reach and the shading's normal offset), swept
/// away from the light (`towards_light` points at it) until they leave `room` (the
/// receivers' bounds), as the 16 points whose convex hull holds it. `None` when the sweep
/// never leaves the room (a light along no axis's slab: unbounded).
pub fn sweep(caster: Bounds, towards_light: Vec3, room: Bounds, margin: f32) -> Option<[Vec3; 16]> {
    let (lo, hi) = (caster.0 - Vec3::splat(margin), caster.1 + Vec3::splat(margin));
    // Receivers lie inside `room`: the sweep stops where the last corner has left it. The
    // exit along `-towards_light` is the least over the three slabs of each slab's exit, so
    // its greatest value over the box is at most the least over the slabs of each slab's
    // greatest exit at a corner.
    let d = -towards_light;
    let mut reach = f32::INFINITY;
    for axis in 0..3 {
        let da = d[axis];
        if da.abs() < 1e-6 {
            continue;
        }
        let far_wall = if da > 0.0 { room.1[axis] } else { room.0[axis] };
        let from = if da > 0.0 { lo[axis] } else { hi[axis] };
        reach = reach.min(((far_wall - from) / da).max(0.0));
    }
    if !reach.is_finite() {
        return None;
    }
    let c = corners((lo, hi));
    Some(std::array::from_fn(|k| c[k / 2] + d * reach * (k % 2) as f32))
}

/// Whether boxes `a` and `b` meet.
pub fn overlap(a: Bounds, b: Bounds) -> bool {
    !(b.0.cmpgt(a.1).any() || b.1.cmplt(a.0).any())
}

/// The pixels of a `w × h` eye image (view `view_proj`) that can show a point of the
/// convex hull of `hull` (a [`sweep`]). `None` when no such point is in front of the eye or
/// inside the image; the whole image when part of the hull lies behind the eye (its
/// projection is unbounded).
pub fn receiver_rect(hull: &[Vec3], view_proj: Mat4, w: u32, h: u32) -> Option<PixelRect> {
    let full = PixelRect { x: 0, y: 0, width: w, height: h };
    let hull: Vec<Vec4> = hull.iter().map(|p| view_proj * p.extend(1.0)).collect();
    // (`w` is affine: when every point of the hull is behind the eye, so is the region.)
    if hull.iter().all(|c| c.w <= 0.0) {
        return None;
    }
    if hull.iter().any(|c| c.w <= 1e-4) {
        return Some(full);
    }
    let mut min = glam::Vec2::splat(f32::INFINITY);
    let mut max = glam::Vec2::splat(f32::NEG_INFINITY);
    for c in hull {
        let ndc = c.truncate() / c.w;
        let px = glam::Vec2::new((ndc.x * 0.5 + 0.5) * w as f32, (0.5 - ndc.y * 0.5) * h as f32);
        min = min.min(px);
        max = max.max(px);
    }
    // One pixel more each side: the shading point is the pixel's centre.
    let x0 = (min.x.floor() - 1.0).clamp(0.0, w as f32) as u32;
    let y0 = (min.y.floor() - 1.0).clamp(0.0, h as f32) as u32;
    let x1 = (max.x.ceil() + 1.0).clamp(0.0, w as f32) as u32;
    let y1 = (max.y.ceil() + 1.0).clamp(0.0, h as f32) as u32;
    (x1 > x0 && y1 > y0).then_some(PixelRect { x: x0, y: y0, width: x1 - x0, height: y1 - y0 })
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
        let usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC;
        let tex = |label, format| crate::render::image_texture(d, label, (w, h), samples, format, usage);
        RoomLayer {
            colour: [tex("room layer colour", colour), tex("room layer colour", colour)],
            depth: [tex("room layer depth", depth), tex("room layer depth", depth)],
            key: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vistel_scene::{CameraPose, perspective};

    /// A point of the unit cube from a counter (a fixed low-discrepancy sequence).
    fn sample(k: u32) -> Vec3 {
        let f = |b: f32| (k as f32 * b).fract();
        Vec3::new(f(0.618_034), f(0.754_878), f(0.569_840))
    }

    /// Every point of the swept, grown caster box that lies inside the room and in front of
    /// the eye projects into the rectangle.
    #[test]
    fn the_rectangle_holds_the_swept_box() {
        let towards_light = Vec3::new(-0.45, 0.8, 0.4).normalize();
        let room = (Vec3::new(-3.0, 0.0, -3.0), Vec3::new(3.0, 2.8, 3.0));
        let eye = CameraPose::look_at(Vec3::new(0.0, 1.5, 2.6), Vec3::new(0.0, 0.7, 0.0));
        let vp = perspective(1.0, 16.0 / 9.0, 0.05, 40.0) * eye.view_matrix();
        let (w, h) = (320, 180);
        let margin = 0.03;
        for (lo, hi) in [
            (Vec3::new(-0.3, 0.4, -0.2), Vec3::new(0.1, 1.4, 0.3)),
            (Vec3::new(1.0, 0.0, -1.5), Vec3::new(1.6, 1.3, -0.9)),
            (Vec3::new(-2.9, 0.5, -2.9), Vec3::new(-2.5, 1.5, -2.4)),
        ] {
            let hull = sweep((lo, hi), towards_light, room, margin).expect("bounded");
            let r = receiver_rect(&hull, vp, w, h).expect("visible");
            assert!(r.area() < (w * h) as u64, "{r:?} is the whole image");
            let mut inside = 0;
            for k in 0..20_000 {
                let s = sample(k);
                let p =
                    (lo - Vec3::splat(margin)) + s * (hi - lo + Vec3::splat(2.0 * margin)) - towards_light * s.x * 10.0;
                if p.cmplt(room.0).any() || p.cmpgt(room.1).any() {
                    continue;
                }
                let c = vp * p.extend(1.0);
                let (x, y) = ((c.x / c.w * 0.5 + 0.5) * w as f32, (0.5 - c.y / c.w * 0.5) * h as f32);
                if !(0.0..w as f32).contains(&x) || !(0.0..h as f32).contains(&y) {
                    continue;
                }
                inside += 1;
                let swept = bounds_of(hull).expect("16 points");
                assert!(overlap(swept, (p, p)), "{p} outside the sweep's bounds");
                let (px, py) = (x as u32, y as u32);
                assert!(
                    px >= r.x && px < r.x + r.width && py >= r.y && py < r.y + r.height,
                    "{p} at ({x}, {y}) outside {r:?}"
                );
            }
            assert!(inside > 1000, "{inside} samples tested");
        }
        // Behind the eye: nothing to draw; reaching behind it: the whole image.
        let behind = (Vec3::new(-0.2, 1.4, 2.8), Vec3::new(0.2, 1.6, 2.95));
        let rect = |b: Bounds, towards: Vec3| receiver_rect(&sweep(b, towards, room, 0.0).expect("bounded"), vp, w, h);
        assert_eq!(rect(behind, -Vec3::Y), None);
        let around = (Vec3::new(-0.2, 1.0, 2.5), Vec3::new(0.2, 1.6, 2.95));
        assert_eq!(rect(around, Vec3::Y), Some(PixelRect { x: 0, y: 0, width: w, height: h }));
    }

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
