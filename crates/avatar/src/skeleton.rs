//! Skeletons (joint hierarchies with rest offsets), poses and forward kinematics.

use crate::error::{AvatarError, Result};
use glam::{Affine3A, Quat, Vec3};
use vistel_humanoid::{ALL, BONE_COUNT, Bone, Motion};

/// One joint of a skeleton.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// The joint's name in its source (file or canonical).
    pub name: String,
    /// Parent index (`None` for the root).
    pub parent: Option<usize>,
    /// Rest translation from the parent joint, in the parent's frame (metres).
    pub offset: Vec3,
}

/// A joint hierarchy with rest offsets; joints are ordered parents first.
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    joints: Vec<Joint>,
}

impl Skeleton {
    /// Validates a hierarchy: one root, parents before children (so no cycles), finite
    /// offsets.
    pub fn new(joints: Vec<Joint>) -> Result<Self> {
        if joints.is_empty() {
            return Err(AvatarError::Skeleton("no joints".into()));
        }
        let mut roots = 0;
        for (i, j) in joints.iter().enumerate() {
            match j.parent {
                None => roots += 1,
                Some(p) if p >= i => {
                    return Err(AvatarError::Skeleton(format!(
                        "joint `{}` ({i}) has parent {p}, which does not come before it (cycle or bad order)",
                        j.name
                    )));
                }
                Some(_) => {}
            }
            if !j.offset.is_finite() {
                return Err(AvatarError::Skeleton(format!("joint `{}` has a non-finite offset", j.name)));
            }
        }
        if roots != 1 {
            return Err(AvatarError::Skeleton(format!("{roots} root joints; exactly one is needed")));
        }
        Ok(Skeleton { joints })
    }

    /// The joints.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Index of the joint called `name`.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// World transforms of every joint for a root transform (placing the whole figure: the
    /// root joint sits at `root_rotation · offset + root_position`) and local rotations
    /// (`rotations[i]` is joint `i`'s rotation relative to its rest orientation, which is
    /// the identity: rest poses here are defined by offsets alone).
    pub fn forward_kinematics(&self, root_position: Vec3, root_rotation: Quat, rotations: &[Quat]) -> Vec<Affine3A> {
        let mut world: Vec<Affine3A> = Vec::with_capacity(self.joints.len());
        for (i, j) in self.joints.iter().enumerate() {
            let r = rotations.get(i).copied().unwrap_or(Quat::IDENTITY);
            let t = match j.parent {
                None => {
                    Affine3A::from_rotation_translation(root_rotation, root_position)
                        * Affine3A::from_rotation_translation(r, j.offset)
                }
                Some(p) => world[p] * Affine3A::from_rotation_translation(r, j.offset),
            };
            world.push(t);
        }
        world
    }
}

/// A pose of the canonical skeleton: root transform plus one local rotation per canonical
/// bone (relative to the rest T-pose).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Where the figure's origin (between the feet, at floor level in the rest pose) is
    /// placed, metres; the hips joint lands at `root_rotation · hips offset + root_position`.
    pub root_position: Vec3,
    /// Orientation of the whole figure.
    pub root_rotation: Quat,
    /// Local rotations, indexed by [`Bone::index`].
    pub rotations: [Quat; BONE_COUNT],
}

impl Default for Pose {
    fn default() -> Self {
        Pose { root_position: Vec3::ZERO, root_rotation: Quat::IDENTITY, rotations: [Quat::IDENTITY; BONE_COUNT] }
    }
}

impl Pose {
    /// The rest pose with the figure's origin at `root_position`.
    pub fn rest(root_position: Vec3) -> Self {
        Pose { root_position, ..Default::default() }
    }

    /// Local rotation of `bone`.
    pub fn rotation(&self, bone: Bone) -> Quat {
        self.rotations[bone.index()]
    }

    /// Sets `bone` to `degrees` of an anatomical motion (composed after its current rotation
    /// for other motions), refusing angles outside the joint's range.
    pub fn set_motion(&mut self, bone: Bone, motion: Motion, degrees: f32) -> Result<()> {
        let (min, max) = bone.range(motion).ok_or_else(|| AvatarError::NoSuchMotion {
            bone: bone.name().into(),
            motion: format!("{motion:?}").to_lowercase(),
        })?;
        if !degrees.is_finite() || degrees < min || degrees > max {
            return Err(AvatarError::OutOfRange {
                bone: bone.name().into(),
                motion: format!("{motion:?}").to_lowercase(),
                degrees,
                min,
                max,
            });
        }
        let q = bone.anatomical_rotation(motion, degrees).unwrap_or(Quat::IDENTITY);
        self.rotations[bone.index()] = (q * self.rotations[bone.index()]).normalize();
        Ok(())
    }

    /// Replaces NaN, infinite or zero quaternions by the identity, normalises the rest and
    /// returns how many values had to be fixed — bad network or file input never reaches
    /// the geometry.
    pub fn sanitize(&mut self) -> usize {
        let mut fixed = 0;
        let mut fix = |q: &mut Quat| {
            if !q.is_finite() || q.length_squared() < 1e-12 {
                *q = Quat::IDENTITY;
                fixed += 1;
            } else if (q.length_squared() - 1.0).abs() > 1e-4 {
                *q = q.normalize();
                fixed += 1;
            }
        };
        fix(&mut self.root_rotation);
        self.rotations.iter_mut().for_each(&mut fix);
        if !self.root_position.is_finite() {
            self.root_position = Vec3::ZERO;
            fixed += 1;
        }
        fixed
    }

    /// Largest rotation angle between this pose and `other` over the bones, degrees.
    pub fn max_angle_to(&self, other: &Pose) -> f32 {
        self.rotations.iter().zip(&other.rotations).map(|(a, b)| a.angle_between(*b).to_degrees()).fold(0.0, f32::max)
    }
}

/// Parses a `--flex` argument: `<joint>[.<motion>]=<degrees>`, where joint is a VRM bone name
/// or one of the friendly names `leftElbow`, `leftKnee`, `leftShoulder`, `leftHip`,
/// `leftWrist`, `neck`, `head` (and right side alike); motion defaults to the joint's
/// natural one (abduction for shoulders, flexion otherwise).
pub fn parse_flex(arg: &str) -> Result<(Bone, Motion, f32)> {
    let (lhs, deg) = arg.split_once('=').ok_or_else(|| AvatarError::FlexSyntax(arg.into()))?;
    let degrees: f32 = deg.trim().trim_end_matches('°').parse().map_err(|_| AvatarError::FlexSyntax(arg.into()))?;
    let (joint, motion) = match lhs.split_once('.') {
        Some((j, m)) => (j, Some(Motion::parse(m).ok_or_else(|| AvatarError::FlexSyntax(arg.into()))?)),
        None => (lhs, None),
    };
    let joint = joint.trim();
    let friendly = |side: &str, rest: &str| -> Option<(Bone, Motion)> {
        let s = |n: &str| Bone::from_name(&format!("{side}{n}"));
        match rest {
            "Elbow" => Some((s("LowerArm")?, Motion::Flexion)),
            "Knee" => Some((s("LowerLeg")?, Motion::Flexion)),
            "Shoulder" => Some((s("UpperArm")?, Motion::Abduction)),
            "Hip" => Some((s("UpperLeg")?, Motion::Flexion)),
            "Wrist" => Some((s("Hand")?, Motion::Flexion)),
            "Ankle" => Some((s("Foot")?, Motion::Flexion)),
            _ => None,
        }
    };
    let found = ["left", "right"]
        .iter()
        .find_map(|side| joint.strip_prefix(side).and_then(|rest| friendly(side, rest)))
        .or_else(|| {
            Bone::from_name(joint).map(|b| {
                let natural = if matches!(b, Bone::LeftUpperArm | Bone::RightUpperArm) {
                    Motion::Abduction
                } else {
                    Motion::Flexion
                };
                (b, natural)
            })
        })
        .ok_or_else(|| AvatarError::UnknownJoint(joint.into()))?;
    Ok((found.0, motion.unwrap_or(found.1), degrees))
}

/// The canonical skeleton with the given rest offsets (one per canonical bone, from its
/// parent joint).
pub fn canonical(offsets: &[Vec3; BONE_COUNT]) -> Result<Skeleton> {
    Skeleton::new(
        ALL.iter()
            .map(|b| Joint { name: b.name().into(), parent: b.parent().map(Bone::index), offset: offsets[b.index()] })
            .collect(),
    )
}
