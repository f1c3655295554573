// Generated table: VRM 1.0 humanoid bones in canonical (wire) order.
/// Every bone of the canonical skeleton, in canonical order (parents before children).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Bone {
    /// VRM `hips`.
    Hips,
    /// VRM `spine`.
    Spine,
    /// VRM `chest`.
    Chest,
    /// VRM `upperChest`.
    UpperChest,
    /// VRM `neck`.
    Neck,
    /// VRM `head`.
    Head,
    /// VRM `leftEye`.
    LeftEye,
    /// VRM `rightEye`.
    RightEye,
    /// VRM `jaw`.
    Jaw,
    /// VRM `leftUpperLeg`.
    LeftUpperLeg,
    /// VRM `leftLowerLeg`.
    LeftLowerLeg,
    /// VRM `leftFoot`.
    LeftFoot,
    /// VRM `leftToes`.
    LeftToes,
    /// VRM `rightUpperLeg`.
    RightUpperLeg,
    /// VRM `rightLowerLeg`.
    RightLowerLeg,
    /// VRM `rightFoot`.
    RightFoot,
    /// VRM `rightToes`.
    RightToes,
    /// VRM `leftShoulder`.
    LeftShoulder,
    /// VRM `leftUpperArm`.
    LeftUpperArm,
    /// VRM `leftLowerArm`.
    LeftLowerArm,
    /// VRM `leftHand`.
    LeftHand,
    /// VRM `leftThumbMetacarpal`.
    LeftThumbMetacarpal,
    /// VRM `leftThumbProximal`.
    LeftThumbProximal,
    /// VRM `leftThumbDistal`.
    LeftThumbDistal,
    /// VRM `leftIndexProximal`.
    LeftIndexProximal,
    /// VRM `leftIndexIntermediate`.
    LeftIndexIntermediate,
    /// VRM `leftIndexDistal`.
    LeftIndexDistal,
    /// VRM `leftMiddleProximal`.
    LeftMiddleProximal,
    /// VRM `leftMiddleIntermediate`.
    LeftMiddleIntermediate,
    /// VRM `leftMiddleDistal`.
    LeftMiddleDistal,
    /// VRM `leftRingProximal`.
    LeftRingProximal,
    /// VRM `leftRingIntermediate`.
    LeftRingIntermediate,
    /// VRM `leftRingDistal`.
    LeftRingDistal,
    /// VRM `leftLittleProximal`.
    LeftLittleProximal,
    /// VRM `leftLittleIntermediate`.
    LeftLittleIntermediate,
    /// VRM `leftLittleDistal`.
    LeftLittleDistal,
    /// VRM `rightShoulder`.
    RightShoulder,
    /// VRM `rightUpperArm`.
    RightUpperArm,
    /// VRM `rightLowerArm`.
    RightLowerArm,
    /// VRM `rightHand`.
    RightHand,
    /// VRM `rightThumbMetacarpal`.
    RightThumbMetacarpal,
    /// VRM `rightThumbProximal`.
    RightThumbProximal,
    /// VRM `rightThumbDistal`.
    RightThumbDistal,
    /// VRM `rightIndexProximal`.
    RightIndexProximal,
    /// VRM `rightIndexIntermediate`.
    RightIndexIntermediate,
    /// VRM `rightIndexDistal`.
    RightIndexDistal,
    /// VRM `rightMiddleProximal`.
    RightMiddleProximal,
    /// VRM `rightMiddleIntermediate`.
    RightMiddleIntermediate,
    /// VRM `rightMiddleDistal`.
    RightMiddleDistal,
    /// VRM `rightRingProximal`.
    RightRingProximal,
    /// VRM `rightRingIntermediate`.
    RightRingIntermediate,
    /// VRM `rightRingDistal`.
    RightRingDistal,
    /// VRM `rightLittleProximal`.
    RightLittleProximal,
    /// VRM `rightLittleIntermediate`.
    RightLittleIntermediate,
    /// VRM `rightLittleDistal`.
    RightLittleDistal,
}

/// Number of canonical bones.
pub const BONE_COUNT: usize = 55;

/// All bones in canonical order.
pub const ALL: [Bone; BONE_COUNT] = [
    Bone::Hips,
    Bone::Spine,
    Bone::Chest,
    Bone::UpperChest,
    Bone::Neck,
    Bone::Head,
    Bone::LeftEye,
    Bone::RightEye,
    Bone::Jaw,
    Bone::LeftUpperLeg,
    Bone::LeftLowerLeg,
    Bone::LeftFoot,
    Bone::LeftToes,
    Bone::RightUpperLeg,
    Bone::RightLowerLeg,
    Bone::RightFoot,
    Bone::RightToes,
    Bone::LeftShoulder,
    Bone::LeftUpperArm,
    Bone::LeftLowerArm,
    Bone::LeftHand,
    Bone::LeftThumbMetacarpal,
    Bone::LeftThumbProximal,
    Bone::LeftThumbDistal,
    Bone::LeftIndexProximal,
    Bone::LeftIndexIntermediate,
    Bone::LeftIndexDistal,
    Bone::LeftMiddleProximal,
    Bone::LeftMiddleIntermediate,
    Bone::LeftMiddleDistal,
    Bone::LeftRingProximal,
    Bone::LeftRingIntermediate,
    Bone::LeftRingDistal,
    Bone::LeftLittleProximal,
    Bone::LeftLittleIntermediate,
    Bone::LeftLittleDistal,
    Bone::RightShoulder,
    Bone::RightUpperArm,
    Bone::RightLowerArm,
    Bone::RightHand,
    Bone::RightThumbMetacarpal,
    Bone::RightThumbProximal,
    Bone::RightThumbDistal,
    Bone::RightIndexProximal,
    Bone::RightIndexIntermediate,
    Bone::RightIndexDistal,
    Bone::RightMiddleProximal,
    Bone::RightMiddleIntermediate,
    Bone::RightMiddleDistal,
    Bone::RightRingProximal,
    Bone::RightRingIntermediate,
    Bone::RightRingDistal,
    Bone::RightLittleProximal,
    Bone::RightLittleIntermediate,
    Bone::RightLittleDistal,
];

/// VRM 1.0 names in canonical order.
pub(crate) const VRM_NAMES: [&str; BONE_COUNT] = [
    "hips",
    "spine",
    "chest",
    "upperChest",
    "neck",
    "head",
    "leftEye",
    "rightEye",
    "jaw",
    "leftUpperLeg",
    "leftLowerLeg",
    "leftFoot",
    "leftToes",
    "rightUpperLeg",
    "rightLowerLeg",
    "rightFoot",
    "rightToes",
    "leftShoulder",
    "leftUpperArm",
    "leftLowerArm",
    "leftHand",
    "leftThumbMetacarpal",
    "leftThumbProximal",
    "leftThumbDistal",
    "leftIndexProximal",
    "leftIndexIntermediate",
    "leftIndexDistal",
    "leftMiddleProximal",
    "leftMiddleIntermediate",
    "leftMiddleDistal",
    "leftRingProximal",
    "leftRingIntermediate",
    "leftRingDistal",
    "leftLittleProximal",
    "leftLittleIntermediate",
    "leftLittleDistal",
    "rightShoulder",
    "rightUpperArm",
    "rightLowerArm",
    "rightHand",
    "rightThumbMetacarpal",
    "rightThumbProximal",
    "rightThumbDistal",
    "rightIndexProximal",
    "rightIndexIntermediate",
    "rightIndexDistal",
    "rightMiddleProximal",
    "rightMiddleIntermediate",
    "rightMiddleDistal",
    "rightRingProximal",
    "rightRingIntermediate",
    "rightRingDistal",
    "rightLittleProximal",
    "rightLittleIntermediate",
    "rightLittleDistal",
];

/// Unity `HumanBodyBones` names (as VMC sends them) in canonical order.
pub(crate) const UNITY_NAMES: [&str; BONE_COUNT] = [
    "Hips",
    "Spine",
    "Chest",
    "UpperChest",
    "Neck",
    "Head",
    "LeftEye",
    "RightEye",
    "Jaw",
    "LeftUpperLeg",
    "LeftLowerLeg",
    "LeftFoot",
    "LeftToes",
    "RightUpperLeg",
    "RightLowerLeg",
    "RightFoot",
    "RightToes",
    "LeftShoulder",
    "LeftUpperArm",
    "LeftLowerArm",
    "LeftHand",
    "LeftThumbProximal",
    "LeftThumbIntermediate",
    "LeftThumbDistal",
    "LeftIndexProximal",
    "LeftIndexIntermediate",
    "LeftIndexDistal",
    "LeftMiddleProximal",
    "LeftMiddleIntermediate",
    "LeftMiddleDistal",
    "LeftRingProximal",
    "LeftRingIntermediate",
    "LeftRingDistal",
    "LeftLittleProximal",
    "LeftLittleIntermediate",
    "LeftLittleDistal",
    "RightShoulder",
    "RightUpperArm",
    "RightLowerArm",
    "RightHand",
    "RightThumbProximal",
    "RightThumbIntermediate",
    "RightThumbDistal",
    "RightIndexProximal",
    "RightIndexIntermediate",
    "RightIndexDistal",
    "RightMiddleProximal",
    "RightMiddleIntermediate",
    "RightMiddleDistal",
    "RightRingProximal",
    "RightRingIntermediate",
    "RightRingDistal",
    "RightLittleProximal",
    "RightLittleIntermediate",
    "RightLittleDistal",
];

/// Parent of each bone (canonical index), `None` for the hips.
pub(crate) const PARENTS: [Option<u8>; BONE_COUNT] = [
    None,
    Some(0),
    Some(1),
    Some(2),
    Some(3),
    Some(4),
    Some(5),
    Some(5),
    Some(5),
    Some(0),
    Some(9),
    Some(10),
    Some(11),
    Some(0),
    Some(13),
    Some(14),
    Some(15),
    Some(3),
    Some(17),
    Some(18),
    Some(19),
    Some(20),
    Some(21),
    Some(22),
    Some(20),
    Some(24),
    Some(25),
    Some(20),
    Some(27),
    Some(28),
    Some(20),
    Some(30),
    Some(31),
    Some(20),
    Some(33),
    Some(34),
    Some(3),
    Some(36),
    Some(37),
    Some(38),
    Some(39),
    Some(40),
    Some(41),
    Some(39),
    Some(43),
    Some(44),
    Some(39),
    Some(46),
    Some(47),
    Some(39),
    Some(49),
    Some(50),
    Some(39),
    Some(52),
    Some(53),
];
