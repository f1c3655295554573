//! Name tags: a participant's name rasterized (Ubuntu Light, from egui's default fonts) onto
//! a tent card standing on the table in front of their seat, readable from both sides.

use crate::mesh::MeshBuilder;
use crate::room::{TABLE_HEIGHT, TABLE_RADIUS};
use crate::scene::{Material, Scene, Seat, Texture, linear_to_srgb};
use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
use glam::{Mat4, Quat, Vec2, Vec3, Vec4};

/// Card size in metres (width, height of one face).
const CARD: Vec2 = Vec2::new(0.30, 0.095);
/// Longest name shown (longer names are cut with an ellipsis).
pub const MAX_NAME_CHARS: usize = 24;

/// Rasterizes `name` dark on a light card, `width × height` texels.
pub fn name_texture(name: &str, width: u32, height: u32) -> Texture {
    let shown: String = if name.chars().count() > MAX_NAME_CHARS {
        name.chars().take(MAX_NAME_CHARS - 1).chain(['…']).collect()
    } else {
        name.chars().filter(|c| !c.is_control()).collect()
    };
    let bg = [0.93f32, 0.92, 0.88];
    let ink = [0.08f32, 0.09, 0.12];
    let mut cover = vec![0.0f32; (width * height) as usize];
    if let Ok(font) = FontRef::try_from_slice(epaint_default_fonts::UBUNTU_LIGHT) {
        // Fit the text: start at 70% of the height and shrink until it fits the width.
        let mut px = height as f32 * 0.7;
        let layout = |px: f32| {
            let f = font.as_scaled(PxScale::from(px));
            let mut x = 0.0;
            let mut glyphs = Vec::new();
            let mut prev = None;
            for ch in shown.chars() {
                let id = f.glyph_id(ch);
                if let Some(p) = prev {
                    x += f.kern(p, id);
                }
                glyphs.push(id.with_scale_and_position(PxScale::from(px), ab_glyph::point(x, f.ascent())));
                x += f.h_advance(id);
                prev = Some(id);
            }
            (glyphs, x, f.ascent() - f.descent())
        };
        let (mut glyphs, mut w, mut h) = layout(px);
        while w > width as f32 * 0.92 && px > 4.0 {
            px *= 0.9;
            (glyphs, w, h) = layout(px);
        }
        let (ox, oy) = ((width as f32 - w) * 0.5, (height as f32 - h) * 0.5);
        for g in glyphs {
            if let Some(outline) = font.outline_glyph(g) {
                let b = outline.px_bounds();
                outline.draw(|x, y, c| {
                    let (px_x, px_y) = (b.min.x + ox + x as f32, b.min.y + oy + y as f32);
                    if px_x >= 0.0 && px_y >= 0.0 && (px_x as u32) < width && (px_y as u32) < height {
                        let i = (px_y as u32 * width + px_x as u32) as usize;
                        cover[i] = (cover[i] + c).min(1.0);
                    }
                });
            }
        }
    }
    let mut rgba = Vec::with_capacity(cover.len() * 4);
    for c in cover {
        for k in 0..3 {
            rgba.push((linear_to_srgb(bg[k] + (ink[k] - bg[k]) * c) * 255.0).round() as u8);
        }
        rgba.push(255);
    }
    Texture { name: format!("name tag {shown}"), width, height, rgba }
}

/// Adds a tent card with `name` on the table in front of `seat`.
pub fn add_name_card(scene: &mut Scene, seat: &Seat, name: &str) {
    let tex = scene.add_texture(name_texture(name, 256, 80));
    let material = scene.add_material(Material {
        name: format!("name card {name}"),
        base_color: Vec4::ONE,
        texture: Some(tex),
        roughness: 0.8,
        emissive: Vec3::splat(0.05),
        double_sided: false,
        // Small text, seen slanted: filtered anisotropically to stay readable.
        anisotropic: true,
    });
    // Model space: the card's ridge along X at height CARD.y, faces leaning ±Z.
    let (hw, h) = (CARD.x * 0.5, CARD.y);
    let lean = 0.025;
    let mut b = MeshBuilder::new();
    let w = Vec4::ONE;
    // Front face (normal towards +Z, text readable from +Z).
    b.quad(
        Vec3::new(-hw, 0.0, lean),
        Vec3::new(hw, 0.0, lean),
        Vec3::new(hw, h, 0.0),
        Vec3::new(-hw, h, 0.0),
        w,
        Vec2::ONE,
    );
    // Back face (towards −Z, readable from −Z).
    b.quad(
        Vec3::new(hw, 0.0, -lean),
        Vec3::new(-hw, 0.0, -lean),
        Vec3::new(-hw, h, 0.0),
        Vec3::new(hw, h, 0.0),
        w,
        Vec2::ONE,
    );
    let mut mesh = b.finish();
    // Texture rows run from the top: flip v so the text is upright.
    for v in &mut mesh.vertices {
        v.uv[1] = 1.0 - v.uv[1];
    }
    let card = scene.add_mesh(mesh);
    let dir = Vec3::new(seat.hips.x, 0.0, seat.hips.z).normalize_or(Vec3::Z);
    let pos = dir * (TABLE_RADIUS - 0.12) + Vec3::Y * TABLE_HEIGHT;
    // +Z of the card faces outwards, towards its owner... and its back faces the centre.
    let yaw = dir.x.atan2(dir.z);
    scene.place(card, material, Mat4::from_rotation_translation(Quat::from_rotation_y(yaw), pos));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_leave_ink_and_long_names_are_cut() {
        let t = name_texture("Ada", 128, 40);
        let dark = t.rgba.chunks(4).filter(|p| p[0] < 100).count();
        assert!(dark > 50, "the name must be drawn ({dark} dark texels)");
        let long = name_texture(&"x".repeat(500), 128, 40);
        assert!(long.name.chars().count() < 40);
        let empty = name_texture("", 64, 20);
        assert!(empty.rgba.chunks(4).all(|p| p[0] > 200));
    }
}
