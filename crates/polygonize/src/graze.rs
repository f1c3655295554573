//! Box faces that graze the skin. Where a region box's face lies along the skin — within a
//! fraction of a cell of it and nearly parallel, as a joint box's side does along a limb
//! whose radius its margin happens to match — the skin crosses the face wherever a
//! millimetre decides: `W` and the grid's surface (a chord of the field's) are cut along
//! curves that need not have the same shape, and the seam cannot close. Such a face is moved
//! out by a cell before anything is cut, so that it clears the skin or crosses it steeply.

use glam::DVec3;
use vistel_field::Aabb;

use crate::zone::Zone;

/// A point of the skin closer to a face than this (cells) grazes it, if its normal is also
/// within [`GRAZE_COS`] of the face's.
pub const GRAZE_CELLS: f64 = 0.5;

/// Cosine of the largest angle between the skin's normal and a face's (either way) at which
/// the skin grazes the face (35°).
pub const GRAZE_COS: f64 = 0.82;

/// How far a grazed face moves out, in cells.
pub const PUSH_CELLS: f64 = 1.0;

/// Points of the skin (posed positions and unit normals), in patches with their bounds (a
/// segment's `W` each), so that a box skips the patches it cannot reach.
pub type SkinPatches = [(Aabb, Vec<(DVec3, DVec3)>)];

/// Moves out by [`PUSH_CELLS`] each face of the boxes of `region` (one region's pieces)
/// that a point of `skin` grazes, for cells of `cell`; points inside another piece of the
/// region by more than the graze distance do not count (the face is inside the region
/// there). Returns how many faces moved.
pub fn push_grazed_faces(region: &mut [Zone], skin: &SkinPatches, cell: f64) -> usize {
    let (near, push) = (GRAZE_CELLS * cell, PUSH_CELLS * cell);
    if !(near.is_finite() && near > 0.0) {
        return 0;
    }
    let mut moved = 0;
    for i in 0..region.len() {
        let Zone::Box { centre, rotation, half, round } = region[i] else { continue };
        let bounds = region[i].bounds().expanded(near);
        // (A matrix: most points are tested against most of a region's boxes.)
        let to_box = glam::DMat3::from_quat(rotation.inverse());
        let flat = half - DVec3::splat(round);
        // Per axis: whether the − and the + face are grazed.
        let mut grazed = [[false; 2]; 3];
        let reached = skin.iter().filter(|(b, _)| !b.intersection(bounds).is_empty());
        // The other pieces that can hold a point near this box.
        let others: Vec<Zone> = region
            .iter()
            .enumerate()
            .filter(|&(o, z)| o != i && !z.bounds().intersection(bounds).is_empty())
            .map(|(_, z)| *z)
            .collect();
        for &(p, n) in reached.flat_map(|(_, points)| points) {
            if !bounds.contains(p) {
                continue;
            }
            let l = to_box * (p - centre);
            let a = l.abs();
            for k in 0..3 {
                // Near the face's plane, on its flat part, and nearly parallel to it.
                let (j1, j2) = ((k + 1) % 3, (k + 2) % 3);
                if (a[k] - half[k]).abs() >= near || a[j1] >= flat[j1] || a[j2] >= flat[j2] {
                    continue;
                }
                let side = usize::from(l[k] > 0.0);
                if grazed[k][side] || to_box.row(k).dot(n).abs() < GRAZE_COS {
                    continue;
                }
                let elsewhere = others.iter().any(|z| z.within(p, -near));
                if !elsewhere {
                    grazed[k][side] = true;
                }
            }
        }
        if grazed.iter().flatten().any(|&g| g) {
            let (mut lo, mut hi) = (-half, half);
            for k in 0..3 {
                if grazed[k][0] {
                    lo[k] -= push;
                    moved += 1;
                }
                if grazed[k][1] {
                    hi[k] += push;
                    moved += 1;
                }
            }
            region[i] =
                Zone::Box { centre: centre + rotation * (0.5 * (lo + hi)), rotation, half: 0.5 * (hi - lo), round };
        }
    }
    moved
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DQuat;

    /// Points and normals of a cylinder of radius `r` along x, from x = −0.3 to 0.3.
    fn limb(r: f64) -> Vec<(Aabb, Vec<(DVec3, DVec3)>)> {
        let mut out = Vec::new();
        for a in 0..60 {
            for k in 0..32 {
                let t = k as f64 / 32.0 * std::f64::consts::TAU;
                let n = DVec3::new(0.0, t.cos(), t.sin());
                out.push((DVec3::new(-0.3 + 0.01 * a as f64, 0.0, 0.0) + r * n, n));
            }
        }
        vec![(Aabb::from_points(out.iter().map(|p| p.0)), out)]
    }

    fn boxed(half: DVec3) -> Zone {
        Zone::Box { centre: DVec3::ZERO, rotation: DQuat::IDENTITY, half, round: 0.002 }
    }

    #[test]
    fn a_face_along_the_limb_moves_out_and_others_stay() {
        // The box's ±y faces lie 1 mm outside a 4 cm limb; its ±z faces 2 cm outside, its
        // ±x faces cross it square.
        let mut region = vec![boxed(DVec3::new(0.1, 0.041, 0.06))];
        let moved = push_grazed_faces(&mut region, &limb(0.04), 0.01);
        assert_eq!(moved, 2);
        let Zone::Box { half, centre, .. } = region[0] else { panic!("a box stays a box") };
        assert!((half.y - 0.051).abs() < 1e-12 && (half.x - 0.1).abs() < 1e-12 && (half.z - 0.06).abs() < 1e-12);
        assert!(centre.length() < 1e-12);
    }

    #[test]
    fn a_graze_inside_another_piece_does_not_count() {
        let mut region = vec![boxed(DVec3::new(0.1, 0.041, 0.06)), boxed(DVec3::new(0.12, 0.08, 0.08))];
        assert_eq!(push_grazed_faces(&mut region, &limb(0.04), 0.01), 0);
    }

    #[test]
    fn balls_and_bad_cells_are_left_alone() {
        let mut region = vec![Zone::ball(DVec3::ZERO, 0.041)];
        assert_eq!(push_grazed_faces(&mut region, &limb(0.04), 0.01), 0);
        let mut region = vec![boxed(DVec3::new(0.1, 0.041, 0.06))];
        assert_eq!(push_grazed_faces(&mut region, &limb(0.04), f64::NAN), 0);
        let bad = [(Aabb::new(DVec3::splat(-1.0), DVec3::ONE), vec![(DVec3::NAN, DVec3::Y)])];
        assert_eq!(push_grazed_faces(&mut region, &bad, 0.01), 0);
    }
}
