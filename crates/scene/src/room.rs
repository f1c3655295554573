//! The meeting room the project builds itself: floor, walls with a window, a round table,
//! chairs around it, floor lamps, a plant and a rug — no external files.

use crate::mesh::{Mesh, MeshBuilder};
use crate::scene::{Material, Scene, Seat, Texture};
use glam::{Mat4, Quat, Vec2, Vec3, Vec4};

/// Room size (metres): x extent, z extent, height.
pub const ROOM: Vec3 = Vec3::new(6.0, 2.8, 5.0);
/// Table top height.
pub const TABLE_HEIGHT: f32 = 0.74;
/// Table radius.
pub const TABLE_RADIUS: f32 = 0.65;
/// Distance of the seats from the table's centre.
pub const SEAT_RADIUS: f32 = 1.05;
/// Seat height (hips above the floor).
pub const SEAT_HEIGHT: f32 = 0.50;

/// Small deterministic hash noise in `[0, 1)`.
fn hash(x: i32, y: i32, seed: u32) -> f32 {
    let mut h =
        (x as u32).wrapping_mul(374_761_393) ^ (y as u32).wrapping_mul(668_265_263) ^ seed.wrapping_mul(2_246_822_519);
    h = (h ^ (h >> 13)).wrapping_mul(1_274_126_177);
    (h ^ (h >> 16)) as f32 / u32::MAX as f32
}

/// Smooth value noise at `(x, y)`.
fn noise(x: f32, y: f32, seed: u32) -> f32 {
    let (xi, yi) = (x.floor() as i32, y.floor() as i32);
    let (fx, fy) = (x - x.floor(), y - y.floor());
    let s = |t: f32| t * t * (3.0 - 2.0 * t);
    let (a, b, c, d) = (hash(xi, yi, seed), hash(xi + 1, yi, seed), hash(xi, yi + 1, seed), hash(xi + 1, yi + 1, seed));
    let (u, v) = (s(fx), s(fy));
    a + (b - a) * u + (c - a) * v + (a - b - c + d) * u * v
}

fn wood(u: f32, v: f32, base: Vec3, planks: f32, seed: u32) -> Vec3 {
    let plank = (v * planks).floor();
    let shade = 0.85 + 0.3 * hash(plank as i32, 7, seed);
    let grain = 0.5 + 0.5 * ((u * 40.0 + noise(u * 6.0, v * planks * 3.0, seed) * 6.0).sin());
    let gap = if (v * planks).fract() < 0.03 { 0.55 } else { 1.0 };
    base * shade * (0.85 + 0.15 * grain) * gap
}

fn textures(scene: &mut Scene) -> [usize; 4] {
    let floor = scene.add_texture(Texture::procedural("floor wood", 256, 256, |u, v| {
        wood(u, v, Vec3::new(0.42, 0.26, 0.14), 8.0, 1)
    }));
    let table = scene.add_texture(Texture::procedural("table wood", 256, 256, |u, v| {
        wood(u, v, Vec3::new(0.30, 0.17, 0.08), 1.0, 2)
    }));
    let wall = scene.add_texture(Texture::procedural("plaster", 128, 128, |u, v| {
        let n = 0.92 + 0.08 * noise(u * 24.0, v * 24.0, 3);
        Vec3::new(0.78, 0.75, 0.70) * n
    }));
    let fabric = scene.add_texture(Texture::procedural("fabric", 64, 64, |u, v| {
        let weave = if ((u * 32.0) as i32 + (v * 32.0) as i32) % 2 == 0 { 1.0 } else { 0.88 };
        Vec3::splat(weave)
    }));
    [floor, table, wall, fabric]
}

fn chair() -> Mesh {
    // Model space: seat centre at the origin's x/z, facing −Z (towards the table).
    let mut b = MeshBuilder::new();
    let frame = Vec4::new(0.15, 0.15, 0.17, 1.0);
    let cushion = Vec4::new(0.16, 0.28, 0.42, 1.0);
    b.cuboid(Vec3::new(0.0, 0.44, 0.0), Vec3::new(0.48, 0.08, 0.46), Quat::IDENTITY, cushion);
    b.cuboid(Vec3::new(0.0, 0.80, 0.22), Vec3::new(0.46, 0.48, 0.06), Quat::from_rotation_x(-0.12), cushion);
    for (x, z) in [(-0.2, -0.19), (0.2, -0.19), (-0.2, 0.19), (0.2, 0.19)] {
        b.cuboid(Vec3::new(x, 0.2, z), Vec3::new(0.035, 0.40, 0.035), Quat::IDENTITY, frame);
    }
    b.finish()
}

fn lamp() -> (Mesh, Mesh) {
    let mut pole = MeshBuilder::new();
    let metal = Vec4::new(0.2, 0.2, 0.22, 1.0);
    pole.cylinder(Vec3::ZERO, 0.16, 0.14, 0.03, 24, metal);
    pole.cylinder(Vec3::new(0.0, 0.03, 0.0), 0.015, 0.015, 1.45, 12, metal);
    let mut shade = MeshBuilder::new();
    shade.cylinder(Vec3::new(0.0, 1.42, 0.0), 0.22, 0.14, 0.28, 32, Vec4::ONE);
    (pole.finish(), shade.finish())
}

fn plant() -> (Mesh, Mesh) {
    let mut pot = MeshBuilder::new();
    pot.cylinder(Vec3::ZERO, 0.16, 0.21, 0.40, 24, Vec4::new(0.55, 0.30, 0.20, 1.0));
    let mut leaves = MeshBuilder::new();
    for k in 0..9 {
        let a = k as f32 * 2.4;
        let r = 0.10 + 0.02 * (k % 3) as f32;
        let c = Vec3::new(a.cos() * r, 0.55 + 0.09 * (k % 4) as f32, a.sin() * r);
        let g = 0.7 + 0.3 * hash(k, 1, 9);
        leaves.ellipsoid(c, Vec3::new(0.14, 0.20, 0.14), 8, 12, Vec4::new(0.12 * g, 0.38 * g, 0.13 * g, 1.0));
    }
    (pot.finish(), leaves.finish())
}

/// Seats for `n` participants, evenly around the table, the first facing −Z... i.e. sitting
/// on the +Z side (towards the default camera) looking at the table's centre.
pub fn seats(n: usize) -> Vec<Seat> {
    (0..n)
        .map(|k| {
            let a = std::f32::consts::FRAC_PI_2 + k as f32 / n.max(1) as f32 * std::f32::consts::TAU;
            let pos = Vec3::new(a.cos() * SEAT_RADIUS, SEAT_HEIGHT, a.sin() * SEAT_RADIUS);
            Seat { hips: pos, facing: Vec3::new(-pos.x, 0.0, -pos.z).normalize() }
        })
        .collect()
}

/// Radius of the round rug under the table and chairs.
const RUG_RADIUS: f32 = 1.7;

/// The floor of a room `2 hx × 2 hz` (at y = 0, facing up) with a hole of radius `hole` (a
/// 64-gon) at its centre, where the rug lies: the rug covers the hole (its own 64-gon, 1 cm
/// wider, holds it whatever their turn), so nothing under it is drawn. UVs as a quad's
/// scaled by `uv_scale` over the whole floor.
fn floor_around(hx: f32, hz: f32, hole: f32, uv_scale: Vec2) -> Mesh {
    use crate::mesh::Vertex;
    const SEGMENTS: usize = 64;
    let vertex = |p: Vec3| Vertex {
        position: p.to_array(),
        normal: [0.0, 1.0, 0.0],
        uv: (Vec2::new((p.x + hx) / (2.0 * hx), (hz - p.z) / (2.0 * hz)) * uv_scale).to_array(),
        color: [1.0; 4],
    };
    // Angles as the cylinders': (cos a, 0, −sin a), counter-clockwise seen from above.
    let dir = |a: f32| Vec3::new(a.cos(), 0.0, -a.sin());
    let to_wall = |d: Vec3| d * (hx / d.x.abs().max(1e-9)).min(hz / d.z.abs().max(1e-9));
    let corner_angle = hz.atan2(hx);
    let corners = [
        (corner_angle, Vec3::new(hx, 0.0, -hz)),
        (std::f32::consts::PI - corner_angle, Vec3::new(-hx, 0.0, -hz)),
        (std::f32::consts::PI + corner_angle, Vec3::new(-hx, 0.0, hz)),
        (std::f32::consts::TAU - corner_angle, Vec3::new(hx, 0.0, hz)),
    ];
    let mut mesh = Mesh::default();
    for k in 0..SEGMENTS {
        let (a0, a1) = (
            k as f32 / SEGMENTS as f32 * std::f32::consts::TAU,
            (k + 1) as f32 / SEGMENTS as f32 * std::f32::consts::TAU,
        );
        // The outline from this segment's ray at the walls to the next, round any corner.
        let mut points = vec![dir(a0) * hole, to_wall(dir(a0))];
        points.extend(corners.iter().filter(|&&(a, _)| a > a0 && a < a1).map(|&(_, c)| c));
        points.extend([to_wall(dir(a1)), dir(a1) * hole]);
        // A fan from the hole's first corner over the convex outline.
        let base = mesh.vertices.len() as u32;
        mesh.vertices.extend(points.iter().map(|&p| vertex(p)));
        for j in 1..points.len() as u32 - 1 {
            mesh.indices.extend([base, base + j, base + j + 1]);
        }
    }
    mesh
}

/// The rug: a disc of `radius`, `height` thick, its top in rings of 64 segments (a renderer
/// drawing the room again where a participant's shadow falls draws whole triangles: rings
/// keep them near the shadow) and its edge; no underside (it lies on the floor). UVs as a
/// cylinder's cap and side.
fn rug(radius: f32, height: f32, color: Vec4) -> Mesh {
    const SEGMENTS: u32 = 64;
    const RINGS: usize = 6;
    let mut b = MeshBuilder::new();
    // A top vertex at direction `d` and radius `r`, with a cylinder cap's UVs.
    let top = |b: &mut MeshBuilder, d: Vec3, r: f32| {
        let uv = Vec2::new(0.5 + 0.5 * d.x * r / radius, 0.5 + 0.5 * d.z * r / radius);
        b.vertex(Vec3::new(0.0, height, 0.0) + d * r, Vec3::Y, uv, color)
    };
    let dir = |a: f32| Vec3::new(a.cos(), 0.0, -a.sin());
    for k in 0..SEGMENTS {
        let (a0, a1) = (
            k as f32 / SEGMENTS as f32 * std::f32::consts::TAU,
            (k + 1) as f32 / SEGMENTS as f32 * std::f32::consts::TAU,
        );
        let (d0, d1) = (dir(a0), dir(a1));
        for j in 0..RINGS {
            let (r0, r1) = (radius * j as f32 / RINGS as f32, radius * (j + 1) as f32 / RINGS as f32);
            let (p10, p11) = (top(&mut b, d0, r1), top(&mut b, d1, r1));
            if j == 0 {
                let c = top(&mut b, d0, 0.0);
                b.triangle(c, p10, p11);
            } else {
                let (p00, p01) = (top(&mut b, d0, r0), top(&mut b, d1, r0));
                b.triangle(p00, p10, p11).triangle(p00, p11, p01);
            }
        }
    }
    b.tube(Vec3::ZERO, radius, radius, height, SEGMENTS, color);
    b.finish()
}

/// The meeting room with chairs for `participants` people (at least one chair, at most 16).
pub fn meeting_room(participants: usize) -> Scene {
    let mut s = Scene::default();
    let [floor_t, table_t, wall_t, fabric_t] = textures(&mut s);
    let (hx, hz, h) = (ROOM.x * 0.5, ROOM.z * 0.5, ROOM.y);

    // The floor's planks are seen at grazing angles: the only texture filtered
    // anisotropically.
    let textured = |s: &mut Scene, name: &str, t: usize, rough: f32, anisotropic: bool| {
        s.add_material(Material {
            name: name.into(),
            base_color: Vec4::ONE,
            texture: Some(t),
            roughness: rough,
            emissive: Vec3::ZERO,
            double_sided: false,
            anisotropic,
        })
    };
    let floor_m = textured(&mut s, "floor", floor_t, 0.55, true);
    let wall_m = textured(&mut s, "wall", wall_t, 0.95, false);
    let table_m = textured(&mut s, "table", table_t, 0.35, false);
    let fabric_m = textured(&mut s, "fabric", fabric_t, 0.95, false);
    let plain_m = s.add_material(Material::matte("painted", Vec3::ONE));
    let sky_m = s.add_material(Material {
        name: "window sky".into(),
        base_color: Vec4::new(0.0, 0.0, 0.0, 1.0),
        texture: None,
        roughness: 1.0,
        emissive: Vec3::new(0.75, 0.86, 1.0) * 1.1,
        double_sided: false,
        anisotropic: false,
    });
    let shade_m = s.add_material(Material {
        name: "lamp shade".into(),
        base_color: Vec4::new(0.9, 0.85, 0.7, 1.0),
        texture: None,
        roughness: 1.0,
        emissive: Vec3::new(1.0, 0.85, 0.6) * 0.9,
        double_sided: false,
        anisotropic: false,
    });

    // Floor (around the rug: the floor under it never shows) and ceiling.
    let floor = s.add_mesh(floor_around(hx, hz, RUG_RADIUS - 0.01, Vec2::new(3.0, 2.5)));
    s.place_unshadowed(floor, floor_m, Mat4::IDENTITY);
    let mut b = MeshBuilder::new();
    b.quad(
        Vec3::new(-hx, h, -hz),
        Vec3::new(hx, h, -hz),
        Vec3::new(hx, h, hz),
        Vec3::new(-hx, h, hz),
        Vec4::splat(0.95),
        Vec2::ONE,
    );
    let ceiling = s.add_mesh(b.finish());
    s.place_unshadowed(ceiling, plain_m, Mat4::IDENTITY);

    // Walls (inward-facing), one mesh each (a renderer drawing the room again where a
    // participant's shadow may fall tests each mesh's bounds). The back wall (−Z) has a
    // window: four panels around the opening.
    let (wx0, wx1, wy0, wy1) = (-1.3f32, 1.3f32, 0.9f32, 2.2f32);
    let mut b = MeshBuilder::new();
    let wc = Vec4::ONE;
    let uv = |w: f32, hh: f32| Vec2::new(w, hh) * 0.8;
    let back = -hz;
    for (x0, x1, y0, y1) in [(-hx, wx0, 0.0, h), (wx1, hx, 0.0, h), (wx0, wx1, 0.0, wy0), (wx0, wx1, wy1, h)] {
        b.quad(
            Vec3::new(x0, y0, back),
            Vec3::new(x1, y0, back),
            Vec3::new(x1, y1, back),
            Vec3::new(x0, y1, back),
            wc,
            uv(x1 - x0, y1 - y0),
        );
    }
    let mut walls = vec![s.add_mesh(b.finish())];
    let mut b = MeshBuilder::new();
    b.quad(
        Vec3::new(hx, 0.0, hz),
        Vec3::new(-hx, 0.0, hz),
        Vec3::new(-hx, h, hz),
        Vec3::new(hx, h, hz),
        wc,
        uv(ROOM.x, h),
    );
    walls.push(s.add_mesh(b.finish()));
    let mut b = MeshBuilder::new();
    b.quad(
        Vec3::new(-hx, 0.0, hz),
        Vec3::new(-hx, 0.0, -hz),
        Vec3::new(-hx, h, -hz),
        Vec3::new(-hx, h, hz),
        wc,
        uv(ROOM.z, h),
    );
    walls.push(s.add_mesh(b.finish()));
    let mut b = MeshBuilder::new();
    b.quad(
        Vec3::new(hx, 0.0, -hz),
        Vec3::new(hx, 0.0, hz),
        Vec3::new(hx, h, hz),
        Vec3::new(hx, h, -hz),
        wc,
        uv(ROOM.z, h),
    );
    walls.push(s.add_mesh(b.finish()));
    for wall in walls {
        s.place_unshadowed(wall, wall_m, Mat4::IDENTITY);
    }

    // Window: the bright sky behind, a frame and mullions in front.
    let mut b = MeshBuilder::new();
    b.quad(
        Vec3::new(wx0, wy0, back - 0.05),
        Vec3::new(wx1, wy0, back - 0.05),
        Vec3::new(wx1, wy1, back - 0.05),
        Vec3::new(wx0, wy1, back - 0.05),
        Vec4::ONE,
        Vec2::ONE,
    );
    let sky = s.add_mesh(b.finish());
    let mut inst =
        crate::scene::Instance { mesh: sky, material: sky_m, transform: Mat4::IDENTITY, casts_shadow: false };
    s.instances.push(inst.clone());
    let mut b = MeshBuilder::new();
    let frame = Vec4::new(0.92, 0.92, 0.9, 1.0);
    let t = 0.06;
    for (c, sz) in [
        (Vec3::new(0.0, wy0, back), Vec3::new(wx1 - wx0 + 2.0 * t, t, 0.1)),
        (Vec3::new(0.0, wy1, back), Vec3::new(wx1 - wx0 + 2.0 * t, t, 0.1)),
        (Vec3::new(wx0, 0.5 * (wy0 + wy1), back), Vec3::new(t, wy1 - wy0, 0.1)),
        (Vec3::new(wx1, 0.5 * (wy0 + wy1), back), Vec3::new(t, wy1 - wy0, 0.1)),
        (Vec3::new(0.0, 0.5 * (wy0 + wy1), back), Vec3::new(0.04, wy1 - wy0, 0.06)),
        (Vec3::new(0.0, 0.5 * (wy0 + wy1), back), Vec3::new(wx1 - wx0, 0.04, 0.06)),
    ] {
        b.cuboid(c, sz, Quat::IDENTITY, frame);
    }
    let window_frame = s.add_mesh(b.finish());
    s.place_unshadowed(window_frame, plain_m, Mat4::IDENTITY);

    // Rug, table.
    let rug = s.add_mesh(rug(RUG_RADIUS, 0.01, Vec4::new(0.45, 0.12, 0.12, 1.0)));
    s.place_unshadowed(rug, fabric_m, Mat4::IDENTITY);
    let mut b = MeshBuilder::new();
    b.cylinder(Vec3::new(0.0, TABLE_HEIGHT - 0.04, 0.0), TABLE_RADIUS, TABLE_RADIUS, 0.04, 64, Vec4::ONE);
    b.cylinder(Vec3::new(0.0, 0.0, 0.0), 0.30, 0.30, 0.03, 32, Vec4::splat(0.6));
    b.cylinder(Vec3::new(0.0, 0.03, 0.0), 0.06, 0.06, TABLE_HEIGHT - 0.07, 16, Vec4::splat(0.6));
    let table = s.add_mesh(b.finish());
    s.place(table, table_m, Mat4::IDENTITY);

    // Chairs at the seats (chair model faces −Z; turn it to face the table).
    let chair_mesh = s.add_mesh(chair());
    let n = participants.clamp(1, 16);
    s.seats = seats(n);
    for seat in s.seats.clone() {
        let yaw = (-seat.facing.x).atan2(-seat.facing.z);
        let m = Mat4::from_rotation_translation(Quat::from_rotation_y(yaw), Vec3::new(seat.hips.x, 0.0, seat.hips.z));
        s.place(chair_mesh, fabric_m, m);
    }

    // Lamps in two corners, a plant in a third.
    let (pole, shade) = lamp();
    let (pole, shade) = (s.add_mesh(pole), s.add_mesh(shade));
    for (x, z) in [(-hx + 0.45, -hz + 0.45), (hx - 0.45, -hz + 0.45)] {
        let m = Mat4::from_translation(Vec3::new(x, 0.0, z));
        s.place(pole, plain_m, m);
        inst = crate::scene::Instance { mesh: shade, material: shade_m, transform: m, casts_shadow: true };
        s.instances.push(inst.clone());
    }
    let (pot, leaves) = plant();
    let (pot, leaves) = (s.add_mesh(pot), s.add_mesh(leaves));
    let m = Mat4::from_translation(Vec3::new(-hx + 0.5, 0.0, hz - 0.6));
    s.place(pot, plain_m, m);
    s.place(leaves, plain_m, m);
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rug: its top faces up in rings with a cap's UVs, its edge outwards; its top's
    /// area the 64-gon's.
    #[test]
    fn the_rug_is_a_ringed_disc() {
        let r = rug(RUG_RADIUS, 0.01, Vec4::ONE);
        let mut top = 0.0;
        for t in r.indices.chunks_exact(3) {
            let p: Vec<Vec3> = t.iter().map(|&i| Vec3::from(r.vertices[i as usize].position)).collect();
            let n = (p[1] - p[0]).cross(p[2] - p[0]);
            let centre = (p[0] + p[1] + p[2]) / 3.0;
            if (centre.y - 0.01).abs() < 1e-6 {
                assert!(n.y >= 0.0, "the top faces up");
                top += 0.5 * n.y;
            } else {
                assert!(n.dot(centre * Vec3::new(1.0, 0.0, 1.0)) > 0.0, "the edge faces out");
            }
        }
        let polygon = 0.5 * 64.0 * RUG_RADIUS * RUG_RADIUS * (std::f32::consts::TAU / 64.0).sin();
        assert!((top - polygon).abs() < 1e-3, "{top} m²");
        for v in r.vertices.iter().filter(|v| v.normal[1] > 0.5) {
            let p = Vec3::from(v.position);
            let uv = Vec2::new(0.5 + 0.5 * p.x / RUG_RADIUS, 0.5 + 0.5 * p.z / RUG_RADIUS);
            assert!((Vec2::from(v.uv) - uv).length() < 1e-5);
        }
    }

    /// The floor around the rug: facing up, the room's area less the hole's, its UVs the
    /// whole floor's, and the rug covering the hole.
    #[test]
    fn the_floor_leaves_the_rug_its_place() {
        let (hx, hz) = (ROOM.x * 0.5, ROOM.z * 0.5);
        let floor = floor_around(hx, hz, RUG_RADIUS - 0.01, Vec2::new(3.0, 2.5));
        let mut area = 0.0;
        for t in floor.indices.chunks_exact(3) {
            let p: Vec<Vec3> = t.iter().map(|&i| Vec3::from(floor.vertices[i as usize].position)).collect();
            let n = (p[1] - p[0]).cross(p[2] - p[0]);
            assert!(n.y >= 0.0 && n.x.abs() < 1e-6 && n.z.abs() < 1e-6, "a triangle facing {n}");
            area += 0.5 * n.y;
        }
        let r = RUG_RADIUS - 0.01;
        let hole = 0.5 * 64.0 * r * r * (std::f32::consts::TAU / 64.0).sin();
        assert!((area - (ROOM.x * ROOM.z - hole)).abs() < 1e-3, "{area} m²");
        for v in &floor.vertices {
            let p = Vec3::from(v.position);
            assert!(p.x.abs() <= hx + 1e-5 && p.z.abs() <= hz + 1e-5);
            let uv = Vec2::new((p.x + hx) / ROOM.x * 3.0, (hz - p.z) / ROOM.z * 2.5);
            assert!((Vec2::from(v.uv) - uv).length() < 1e-5);
            // Inside the rug's 64-gon wherever the hole's corners fall.
            assert!(p.length() > RUG_RADIUS * (std::f32::consts::PI / 64.0).cos() || p.length() < r + 1e-4);
        }
    }

    #[test]
    fn room_has_every_piece_and_seats_face_the_table() {
        let s = meeting_room(4);
        assert_eq!(s.seats.len(), 4);
        for seat in &s.seats {
            let to_centre = Vec3::new(-seat.hips.x, 0.0, -seat.hips.z).normalize();
            assert!(seat.facing.dot(to_centre) > 0.999);
            assert!((Vec2::new(seat.hips.x, seat.hips.z).length() - SEAT_RADIUS).abs() < 1e-5);
        }
        let names: Vec<&str> = s.materials.iter().map(|m| m.name.as_str()).collect();
        for want in ["floor", "wall", "table", "fabric", "window sky", "lamp shade"] {
            assert!(names.contains(&want), "missing {want}");
        }
        let (lo, hi) = s.bounds().expect("non-empty");
        assert!(lo.y >= -1e-4 && (hi.y - ROOM.y).abs() < 1e-3);
        assert!(s.triangle_count() > 1000);
        assert!(meeting_room(0).seats.len() == 1 && meeting_room(99).seats.len() == 16);
    }

    #[test]
    fn textures_are_deterministic() {
        let (a, b) = (meeting_room(2), meeting_room(2));
        assert_eq!(a.textures, b.textures);
    }
}
