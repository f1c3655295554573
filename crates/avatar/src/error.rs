//! Typed errors of the avatar crate.

/// What can be wrong with a skeleton, pose, motion file or body.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AvatarError {
    /// A BVH file could not be parsed.
    #[error("BVH {source_name}, line {line}: {message}")]
    Bvh {
        /// File name or description.
        source_name: String,
        /// 1-based line number.
        line: usize,
        /// What was wrong.
        message: String,
    },
    /// A skeleton's hierarchy is unusable.
    #[error("skeleton: {0}")]
    Skeleton(String),
    /// A required canonical bone has no source joint.
    #[error("cannot map the skeleton: missing joints {0:?}")]
    MissingJoints(Vec<String>),
    /// A pose or flex request is outside what the joint can do.
    #[error("{bone}: {motion} of {degrees}° is outside the joint's range {min}..={max}°")]
    OutOfRange {
        /// Bone name.
        bone: String,
        /// Motion name.
        motion: String,
        /// Requested angle.
        degrees: f32,
        /// Lower limit.
        min: f32,
        /// Upper limit.
        max: f32,
    },
    /// A bone has no such anatomical motion.
    #[error("{bone} has no {motion} motion")]
    NoSuchMotion {
        /// Bone name.
        bone: String,
        /// Motion name.
        motion: String,
    },
    /// A flex argument could not be understood.
    #[error("cannot read `{0}`: expected <joint>=<degrees> (e.g. leftElbow=120, leftUpperArm.abduct=90)")]
    FlexSyntax(String),
    /// An unknown joint name.
    #[error("unknown joint `{0}` (use VRM names such as leftLowerArm, or leftElbow / leftKnee / leftShoulder)")]
    UnknownJoint(String),
    /// A frame index or time outside a clip.
    #[error("frame {frame} is outside the clip (it has {count} frames)")]
    FrameOutOfRange {
        /// Requested frame.
        frame: usize,
        /// Frames in the clip.
        count: usize,
    },
    /// A body parameter is out of range.
    #[error("body parameter `{name}` = {value} is outside {min}..={max}")]
    BodyParameter {
        /// Parameter name.
        name: &'static str,
        /// Value given.
        value: f32,
        /// Minimum.
        min: f32,
        /// Maximum.
        max: f32,
    },
    /// The field core refused a primitive built for the body.
    #[error("segment `{segment}`: {source}")]
    Field {
        /// Segment name.
        segment: String,
        /// The field error.
        #[source]
        source: vistel_field::FieldError,
    },
    /// An imported body (glTF) is unusable.
    #[error("importing {source_name}: {message}")]
    Import {
        /// File name.
        source_name: String,
        /// What was wrong.
        message: String,
    },
    /// A grid cell outside what baking accepts.
    #[error("grid cell {0} m must be between 0.001 and 0.1 m")]
    GridCell(f64),
    /// The baked grids would take more memory than allowed.
    #[error(
        "the field grids at a {cell} m cell would take {bytes} bytes, over the budget of {budget} bytes (use a coarser cell or a bigger budget)"
    )]
    GridBudget {
        /// Bytes the grids need.
        bytes: usize,
        /// The budget.
        budget: usize,
        /// The cell asked for.
        cell: f64,
    },
}

/// Result alias of the avatar crate.
pub type Result<T> = std::result::Result<T, AvatarError>;
