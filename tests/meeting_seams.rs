//! The skins of a 16-person meeting close in the frames that once left seams open: bots on
//! even seats play the CMU clip's upper body (arms that hang and rest against the torso),
//! every seat has its own gestures — the poses `vistel bench` renders.

use vistel::meeting::{PARTICIPANT_CELL, seated_pose, with_upper_body};
use vistel_avatar::{BakedBody, Body, BodyParams, BvhClip, Gestures, GridSettings, PosedBody, Retarget};
use vistel_polygonize::{Layout, check, polygonize_regions_posed};

const CMU: &str = "/usr/share/assimp/models/BVH/01_01.bvh";

#[test]
fn arms_resting_against_the_torso_leave_no_seam_open() {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let layout = Layout::new(&body, PARTICIPANT_CELL);
    let baked = BakedBody::bake(&body, &GridSettings::default(), &|_, _| {}).expect("bakes");
    let clip = BvhClip::load(std::path::Path::new(CMU))
        .unwrap_or_else(|e| panic!("{e}: install assimp-testmodels (scripts/ensure-deps.sh)"));
    let rt = Retarget::cmu(&clip, &body.params.bone_directions(), body.params.offsets()[0].y).expect("retargets");
    let room = vistel_scene::meeting_room(16);
    // (seat, frame at 30 Hz): each left one or two seams open when retries stopped early.
    for (k, f) in [(2usize, 0u32), (4, 4), (6, 3), (8, 28), (10, 28)] {
        let base = seated_pose(&body, &room.seats[k], k, &[]).expect("seated");
        let t = f as f32 / 30.0;
        let upper = rt.pose_at_time(&clip, (t + 1.7 * k as f32) % clip.duration()).expect("clip pose");
        let pose = Gestures::new(k as u32 + 1).apply(&with_upper_body(&base, &upper), t);
        let posed = PosedBody::with_grids(&body, &baked, &pose).expect("poses");
        let r = polygonize_regions_posed(&body, &layout, &posed, PARTICIPANT_CELL);
        assert_eq!(r.unmatched_loops, 0, "seat {k}, frame {f}: open seams after {} attempts", r.attempts);
        for m in &r.meshes {
            let s = check(&m.mesh);
            assert!(s.boundary_edges == 0 && s.misoriented_edges == 0, "seat {k}, frame {f}, {}: {s:?}", m.name);
        }
    }
}
