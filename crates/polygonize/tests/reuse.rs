//! Region surfaces kept from frame to frame (`ReusedSurfaces`): every frame's meshes exactly
//! the ones made afresh, whatever moved; the grids nothing moved in handed back.

use vistel_avatar::{BakedBody, Body, BodyParams, GridSettings, Pose, PosedBody};
use vistel_humanoid::{Bone, Motion};
use vistel_polygonize::{
    BatchItem, DrawnSurfaces, Layout, Polygonized, RegionSurfaces, ReusedSurfaces, polygonize_regions_batch,
};

const CELL: f64 = 0.02;

fn pose(moves: &[(Bone, Motion, f32)]) -> Pose {
    let mut p = Pose::rest(glam::Vec3::ZERO);
    for &(b, m, d) in moves {
        p.set_motion(b, m, d).expect("in range");
    }
    p
}

/// The default body, its regions' layout at [`CELL`] and its baked grids.
fn procedural() -> (Body, Layout, BakedBody) {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let layout = Layout::new(&body, CELL);
    let baked = BakedBody::bake(&body, &GridSettings::default(), &|_, _| {}).expect("bakes");
    (body, layout, baked)
}

fn polygonize(body: &Body, layout: &Layout, posed: &[PosedBody], surfaces: &dyn RegionSurfaces) -> Vec<Polygonized> {
    let items: Vec<BatchItem> = posed.iter().map(|p| BatchItem { body, layout, posed: p, avatar: 0 }).collect();
    polygonize_regions_batch(&items, surfaces)
}

fn assert_same(a: &[Polygonized], b: &[Polygonized], frame: usize) {
    assert_eq!(a.len(), b.len());
    for (pa, pb) in a.iter().zip(b) {
        assert_eq!(pa.meshes.len(), pb.meshes.len(), "frame {frame}");
        for (ma, mb) in pa.meshes.iter().zip(&pb.meshes) {
            assert_eq!(ma.mesh, mb.mesh, "frame {frame}, {}: the reused skin differs", ma.name);
            assert_eq!(ma.normals, mb.normals, "frame {frame}, {}", ma.name);
            assert_eq!(ma.colors, mb.colors, "frame {frame}, {}", ma.name);
        }
        assert_eq!(pa.unmatched_loops, pb.unmatched_loops, "frame {frame}");
    }
}

#[test]
fn kept_surfaces_are_exactly_the_surfaces_made_afresh() {
    let (body, layout, baked) = procedural();
    let fresh = DrawnSurfaces { share: 0.5 };
    let reusing = ReusedSurfaces::new(fresh);
    let elbow = |d| (Bone::LeftLowerArm, Motion::Flexion, d);
    let knee = |d| (Bone::RightLowerLeg, Motion::Flexion, d);
    // Two participants: the second one's pose never changes; the first one's elbow moves,
    // then its knee, then nothing, then its shoulder. The elbow and knee stay within the
    // range their boxes were sized for, so the boxes (on the parent bone) stay where they
    // were and only the field inside them tells the frames apart.
    let still = pose(&[(Bone::RightLowerArm, Motion::Flexion, 60.0)]);
    let frames = [
        pose(&[elbow(20.0), knee(10.0)]),
        pose(&[elbow(35.0), knee(10.0)]),
        pose(&[elbow(35.0), knee(25.0)]),
        pose(&[elbow(35.0), knee(25.0)]),
        pose(&[elbow(35.0), knee(25.0), (Bone::LeftUpperArm, Motion::Abduction, 60.0)]),
    ];
    let mut reused_per_frame = Vec::new();
    for (f, moving) in frames.iter().enumerate() {
        let posed = [
            PosedBody::with_grids(&body, &baked, moving).expect("poses"),
            PosedBody::with_grids(&body, &baked, &still).expect("poses"),
        ];
        reusing.next_frame();
        let before = reusing.stats();
        let kept = polygonize(&body, &layout, &posed, &reusing);
        let after = reusing.stats();
        let made = polygonize(&body, &layout, &posed, &fresh);
        assert_same(&kept, &made, f);
        reused_per_frame.push((after.reused - before.reused, after.grids - before.grids));
    }
    let [first, elbow_moved, knee_moved, nothing_moved, shoulder_moved] = reused_per_frame[..] else {
        panic!("five frames")
    };
    assert_eq!(first.0, 0, "nothing to reuse in the first frame");
    // The still participant's grids, and the moving one's away from the elbow.
    assert!(elbow_moved.0 * 2 > elbow_moved.1, "{elbow_moved:?}");
    assert!(elbow_moved.0 < elbow_moved.1, "the elbow's grid is made again: {elbow_moved:?}");
    assert!(knee_moved.0 < knee_moved.1, "the knee's grid is made again: {knee_moved:?}");
    assert_eq!(nothing_moved.0, nothing_moved.1, "a frame like the one before reuses every grid");
    assert!(shoulder_moved.0 < shoulder_moved.1, "{shoulder_moved:?}");
}

#[test]
fn a_broken_pose_is_repaired_the_same_way_every_frame_and_its_surfaces_kept() {
    let (body, layout, baked) = procedural();
    let fresh = DrawnSurfaces { share: 0.5 };
    let reusing = ReusedSurfaces::new(fresh);
    let mut broken = pose(&[(Bone::LeftLowerArm, Motion::Flexion, 30.0)]);
    broken.rotations[Bone::RightLowerLeg.index()] = glam::Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0);
    broken.rotations[Bone::Neck.index()] = glam::Quat::from_xyzw(0.0, 0.0, 0.0, 0.0);
    broken.root_position.x = f32::INFINITY;
    for frame in 0..2 {
        let posed = [PosedBody::with_grids(&body, &baked, &broken).expect("a broken pose is repaired")];
        assert!(posed[0].fixed_values() > 0);
        reusing.next_frame();
        let before = reusing.stats();
        let kept = polygonize(&body, &layout, &posed, &reusing);
        let after = reusing.stats();
        assert_same(&kept, &polygonize(&body, &layout, &posed, &fresh), frame);
        if frame == 1 {
            assert_eq!(after.reused - before.reused, after.grids - before.grids, "the same repair twice");
        }
    }
}
