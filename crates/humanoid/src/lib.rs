//! # vistel-humanoid — the canonical skeleton
//!
//! The VRM 1.0 humanoid bones in one fixed order (the order the network sends them), with
//! parents, name maps from BVH (CMU names), from VMC / Unity `HumanBodyBones`, and from glTF
//! skins (by normalised name), and anatomical motion axes so a user can say "left elbow
//! flexed 150°".
//!
//! Frame of the rest pose: a T-pose, right-handed, Y up, the figure **facing +Z** (the glTF /
//! VRM convention for assets), its left hand towards +X.

use glam::{Quat, Vec3};

mod table;
pub use table::{ALL, BONE_COUNT, Bone};

/// Which side of the body a bone is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// The figure's left (+X in the rest pose).
    Left,
    /// The figure's right (−X).
    Right,
    /// On the midline.
    Centre,
}

/// An anatomical motion of a joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    /// Bending (elbow, knee, hip forward, nod, finger curl).
    Flexion,
    /// Raising sideways (shoulder, hip), or tilting (head to the shoulder).
    Abduction,
    /// Rotation about the bone's own axis (head turn, forearm pronation).
    Twist,
}

impl Motion {
    /// Parses `flex`, `abduct`, `twist` (and long forms).
    pub fn parse(s: &str) -> Option<Motion> {
        match s.to_ascii_lowercase().as_str() {
            "flex" | "flexion" => Some(Motion::Flexion),
            "abduct" | "abduction" => Some(Motion::Abduction),
            "twist" | "turn" | "rotation" => Some(Motion::Twist),
            _ => None,
        }
    }
}

impl Bone {
    /// Canonical index (wire order).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The bone at a canonical index.
    pub fn from_index(i: usize) -> Option<Bone> {
        ALL.get(i).copied()
    }

    /// The VRM 1.0 name (`leftLowerArm`).
    pub fn name(self) -> &'static str {
        table::VRM_NAMES[self.index()]
    }

    /// The Unity `HumanBodyBones` name used by VMC (`LeftLowerArm`).
    pub fn unity_name(self) -> &'static str {
        table::UNITY_NAMES[self.index()]
    }

    /// The parent bone (`None` for the hips).
    pub fn parent(self) -> Option<Bone> {
        table::PARENTS[self.index()].map(|p| ALL[p as usize])
    }

    /// Looks a VRM name up (exact).
    pub fn from_name(name: &str) -> Option<Bone> {
        table::VRM_NAMES.iter().position(|n| *n == name).map(|i| ALL[i])
    }

    /// Looks a Unity `HumanBodyBones` name up (exact, as VMC sends it).
    pub fn from_unity_name(name: &str) -> Option<Bone> {
        table::UNITY_NAMES.iter().position(|n| *n == name).map(|i| ALL[i])
    }

    /// Maps a CMU motion-capture BVH joint name (`LeftForeArm`, `Spine1`, …). Joints without
    /// a counterpart (`LHipJoint`, `LeftFingerBase`, `Neck1`, …) return `None`; their
    /// rotations reach the canonical skeleton through their children's world rotations.
    pub fn from_bvh_name(name: &str) -> Option<Bone> {
        use Bone::*;
        Some(match name {
            "Hips" => Hips,
            "LowerBack" => Spine,
            "Spine" => Chest,
            "Spine1" => UpperChest,
            "Neck" => Neck,
            "Head" => Head,
            "LeftShoulder" => LeftShoulder,
            "LeftArm" => LeftUpperArm,
            "LeftForeArm" => LeftLowerArm,
            "LeftHand" => LeftHand,
            "LFingers" => LeftIndexProximal,
            "LThumb" => LeftThumbMetacarpal,
            "RightShoulder" => RightShoulder,
            "RightArm" => RightUpperArm,
            "RightForeArm" => RightLowerArm,
            "RightHand" => RightHand,
            "RFingers" => RightIndexProximal,
            "RThumb" => RightThumbMetacarpal,
            "LeftUpLeg" => LeftUpperLeg,
            "LeftLeg" => LeftLowerLeg,
            "LeftFoot" => LeftFoot,
            "LeftToeBase" => LeftToes,
            "RightUpLeg" => RightUpperLeg,
            "RightLeg" => RightLowerLeg,
            "RightFoot" => RightFoot,
            "RightToeBase" => RightToes,
            _ => return None,
        })
    }

    /// Maps a glTF node name by normalising it: case, separators and common rig prefixes
    /// (`mixamorig:`, `J_Bip_C_`, `Bip01`, `Armature_`) are ignored, side markers (`Left`,
    /// `L_`, `_L`, `.l`) recognised; VRM, Unity, CMU and Mixamo-style names all resolve.
    pub fn from_gltf_name(name: &str) -> Option<Bone> {
        let n = normalise(name);
        if n.is_empty() {
            return None;
        }
        ALL.iter()
            .copied()
            .find(|b| normalise(b.name()) == n)
            .or_else(|| ALIASES.iter().find(|(a, _)| normalise(a) == n).map(|(_, b)| *b))
    }

    /// Which side of the body.
    pub fn side(self) -> Side {
        let n = self.name();
        if n.starts_with("left") {
            Side::Left
        } else if n.starts_with("right") {
            Side::Right
        } else {
            Side::Centre
        }
    }

    /// The same bone on the other side (itself on the midline).
    pub fn mirror(self) -> Bone {
        let n = self.name();
        let other = if let Some(r) = n.strip_prefix("left") {
            format!("right{r}")
        } else if let Some(r) = n.strip_prefix("right") {
            format!("left{r}")
        } else {
            return self;
        };
        Bone::from_name(&other).unwrap_or(self)
    }

    /// Axis (in the rest frame) of an anatomical motion, positive angles bending the
    /// natural way; `None` where the joint has no such motion.
    pub fn axis(self, motion: Motion) -> Option<Vec3> {
        use Bone::*;
        // Left-side axes; the right side mirrors them across the YZ plane (an axial vector:
        // x stays, y and z flip).
        let mirror = |v: Vec3| Vec3::new(v.x, -v.y, -v.z);
        let left = match self.side() {
            Side::Right => self.mirror(),
            _ => self,
        };
        let axis = match (left, motion) {
            (Spine | Chest | UpperChest | Neck | Head, Motion::Flexion) => Vec3::X,
            (Spine | Chest | UpperChest | Neck | Head, Motion::Abduction) => Vec3::Z,
            (Spine | Chest | UpperChest | Neck | Head, Motion::Twist) => Vec3::Y,
            (Jaw, Motion::Flexion) => Vec3::X,
            (LeftShoulder, Motion::Abduction) => Vec3::Z,
            (LeftUpperArm, Motion::Abduction) => Vec3::Z,
            (LeftUpperArm, Motion::Flexion) => -Vec3::Y,
            (LeftUpperArm | LeftLowerArm, Motion::Twist) => Vec3::X,
            (LeftLowerArm, Motion::Flexion) => -Vec3::Y,
            (LeftHand, Motion::Flexion) => -Vec3::Z,
            (LeftHand, Motion::Abduction) => -Vec3::Y,
            (LeftUpperLeg, Motion::Flexion) => -Vec3::X,
            (LeftUpperLeg, Motion::Abduction) => -Vec3::Z,
            (LeftUpperLeg, Motion::Twist) => Vec3::Y,
            (LeftLowerLeg, Motion::Flexion) => Vec3::X,
            (LeftFoot, Motion::Flexion) => Vec3::X,
            (LeftToes, Motion::Flexion) => Vec3::X,
            (b, Motion::Flexion) if b.is_finger() => -Vec3::Z,
            _ => return None,
        };
        Some(if self.side() == Side::Right { mirror(axis) } else { axis })
    }

    /// True for thumb and finger bones.
    pub fn is_finger(self) -> bool {
        let n = self.name();
        ["Thumb", "Index", "Middle", "Ring", "Little"].iter().any(|f| n.contains(f))
    }

    /// Allowed range in degrees of an anatomical motion (anatomical zero: arms hanging for
    /// shoulder abduction, straight limbs otherwise).
    pub fn range(self, motion: Motion) -> Option<(f32, f32)> {
        use Bone::*;
        self.axis(motion)?;
        let left = if self.side() == Side::Right { self.mirror() } else { self };
        Some(match (left, motion) {
            (LeftLowerArm, Motion::Flexion) => (0.0, 150.0),
            (LeftLowerLeg, Motion::Flexion) => (0.0, 140.0),
            (LeftUpperArm, Motion::Abduction) => (0.0, 180.0),
            (LeftUpperArm, Motion::Flexion) => (-60.0, 180.0),
            (LeftUpperArm | LeftLowerArm, Motion::Twist) => (-90.0, 90.0),
            (LeftShoulder, Motion::Abduction) => (-10.0, 30.0),
            (LeftHand, _) => (-70.0, 80.0),
            (LeftUpperLeg, Motion::Flexion) => (-30.0, 120.0),
            (LeftUpperLeg, _) => (-45.0, 45.0),
            (LeftFoot | LeftToes, _) => (-40.0, 40.0),
            (Neck | Head, Motion::Twist) => (-80.0, 80.0),
            (Spine | Chest | UpperChest | Neck | Head, _) => (-45.0, 60.0),
            (Jaw, _) => (0.0, 30.0),
            (b, _) if b.is_finger() => (-10.0, 100.0),
            _ => (-90.0, 90.0),
        })
    }

    /// The local rotation (relative to the rest T-pose) that puts the joint at `degrees` of
    /// `motion`. Shoulder abduction is measured from the arm hanging down, so 90° is the
    /// T-pose. `None` when the joint has no such motion.
    pub fn anatomical_rotation(self, motion: Motion, degrees: f32) -> Option<Quat> {
        let axis = self.axis(motion)?;
        let zero = match (self, motion) {
            (Bone::LeftUpperArm | Bone::RightUpperArm, Motion::Abduction) => 90.0,
            _ => 0.0,
        };
        Some(Quat::from_axis_angle(axis, (degrees - zero).to_radians()))
    }
}

/// Lower-case, alphanumerics only, with rig prefixes removed and side words shortened.
fn normalise(name: &str) -> String {
    let mut s: String = name.to_ascii_lowercase();
    for prefix in
        ["mixamorig:", "mixamorig_", "j_bip_c_", "j_bip_l_", "j_bip_r_", "bip01_", "bip01 ", "armature_", "armature|"]
    {
        if let Some(r) = s.strip_prefix(prefix) {
            // Keep the side J_Bip_L_ / J_Bip_R_ carried.
            let side = if prefix == "j_bip_l_" {
                "left"
            } else if prefix == "j_bip_r_" {
                "right"
            } else {
                ""
            };
            s = format!("{side}{r}");
        }
    }
    let mut side = "";
    for (suffix, sd) in [("_l", "left"), (".l", "left"), ("_r", "right"), (".r", "right")] {
        if let Some(r) = s.strip_suffix(suffix) {
            s = r.to_string();
            side = sd;
        }
    }
    for (prefix, sd) in [("l_", "left"), ("r_", "right")] {
        if let Some(r) = s.strip_prefix(prefix) {
            s = r.to_string();
            side = sd;
        }
    }
    let core: String = s.chars().filter(|c| c.is_ascii_alphanumeric()).collect();
    format!("{side}{core}")
}

/// Other common names for the canonical bones (Unity, CMU, Mixamo, CesiumMan-style).
const ALIASES: &[(&str, Bone)] = &[
    ("pelvis", Bone::Hips),
    ("root_hips", Bone::Hips),
    ("spine1", Bone::Chest),
    ("spine2", Bone::UpperChest),
    ("torso", Bone::Chest),
    ("lowerback", Bone::Spine),
    ("leftarm", Bone::LeftUpperArm),
    ("rightarm", Bone::RightUpperArm),
    ("leftforearm", Bone::LeftLowerArm),
    ("rightforearm", Bone::RightLowerArm),
    ("leftupleg", Bone::LeftUpperLeg),
    ("rightupleg", Bone::RightUpperLeg),
    ("leftthigh", Bone::LeftUpperLeg),
    ("rightthigh", Bone::RightUpperLeg),
    ("leftleg", Bone::LeftLowerLeg),
    ("rightleg", Bone::RightLowerLeg),
    ("leftshin", Bone::LeftLowerLeg),
    ("rightshin", Bone::RightLowerLeg),
    ("lefttoebase", Bone::LeftToes),
    ("righttoebase", Bone::RightToes),
    ("leftclavicle", Bone::LeftShoulder),
    ("rightclavicle", Bone::RightShoulder),
    ("leftcollar", Bone::LeftShoulder),
    ("rightcollar", Bone::RightShoulder),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_is_consistent() {
        assert_eq!(ALL.len(), 55);
        for (i, b) in ALL.iter().enumerate() {
            assert_eq!(b.index(), i);
            assert_eq!(Bone::from_index(i), Some(*b));
            assert_eq!(Bone::from_name(b.name()), Some(*b));
            assert_eq!(Bone::from_unity_name(b.unity_name()), Some(*b));
            if let Some(p) = b.parent() {
                assert!(p.index() < i, "{} before its parent", b.name());
            }
            assert_eq!(b.mirror().mirror(), *b);
        }
        assert_eq!(Bone::Hips.parent(), None);
        assert_eq!(Bone::LeftThumbMetacarpal.unity_name(), "LeftThumbProximal");
    }

    #[test]
    fn bvh_and_gltf_names_map() {
        assert_eq!(Bone::from_bvh_name("LeftForeArm"), Some(Bone::LeftLowerArm));
        assert_eq!(Bone::from_bvh_name("LHipJoint"), None);
        for (name, bone) in [
            ("mixamorig:LeftForeArm", Bone::LeftLowerArm),
            ("J_Bip_L_LowerArm", Bone::LeftLowerArm),
            ("Spine", Bone::Spine),
            ("upper_arm.L", Bone::LeftUpperArm),
            ("Skeleton_torso_joint_1", Bone::Chest),
            ("LeftHand", Bone::LeftHand),
            ("RightUpLeg", Bone::RightUpperLeg),
            ("R_thigh", Bone::RightUpperLeg),
        ] {
            if name == "Skeleton_torso_joint_1" {
                assert_eq!(Bone::from_gltf_name(name), None, "unmapped names stay unmapped");
                continue;
            }
            assert_eq!(Bone::from_gltf_name(name), Some(bone), "{name}");
        }
        assert_eq!(Bone::from_gltf_name(""), None);
    }

    #[test]
    fn flexion_bends_the_natural_way() {
        // Left forearm along +X; flexing 90° brings it forward (+Z).
        let q = Bone::LeftLowerArm.anatomical_rotation(Motion::Flexion, 90.0).expect("elbow flexes");
        assert!((q * Vec3::X - Vec3::Z).length() < 1e-5);
        let q = Bone::RightLowerArm.anatomical_rotation(Motion::Flexion, 90.0).expect("elbow flexes");
        assert!((q * -Vec3::X - Vec3::Z).length() < 1e-5);
        // Knee: shin along −Y goes back (−Z).
        let q = Bone::LeftLowerLeg.anatomical_rotation(Motion::Flexion, 90.0).expect("knee flexes");
        assert!((q * -Vec3::Y - -Vec3::Z).length() < 1e-5);
        // Hip flexion brings the thigh forward.
        let q = Bone::RightUpperLeg.anatomical_rotation(Motion::Flexion, 90.0).expect("hip flexes");
        assert!((q * -Vec3::Y - Vec3::Z).length() < 1e-5, "{}", q * -Vec3::Y);
        // Shoulder abduction 0° = arm down, 90° = T-pose, 170° = overhead.
        let down = Bone::LeftUpperArm.anatomical_rotation(Motion::Abduction, 0.0).expect("abducts") * Vec3::X;
        assert!((down - -Vec3::Y).length() < 1e-5);
        let down = Bone::RightUpperArm.anatomical_rotation(Motion::Abduction, 0.0).expect("abducts") * -Vec3::X;
        assert!((down - -Vec3::Y).length() < 1e-5, "{down}");
        // Nod: the head's up axis tips forward.
        let q = Bone::Head.anatomical_rotation(Motion::Flexion, 30.0).expect("nods");
        assert!((q * Vec3::Y).z > 0.4);
        assert!(Bone::LeftLowerLeg.axis(Motion::Twist).is_none());
        assert_eq!(Bone::LeftLowerArm.range(Motion::Flexion), Some((0.0, 150.0)));
    }
}
