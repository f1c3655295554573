//! Typed errors of the field crate: each says what is wrong and where.

use glam::DVec3;
use std::fmt;

/// A short list of indices for error messages: the first few and a count.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IndexList(pub Vec<u32>);

impl fmt::Display for IndexList {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        const SHOWN: usize = 8;
        let shown: Vec<String> = self.0.iter().take(SHOWN).map(u32::to_string).collect();
        write!(f, "[{}]", shown.join(", "))?;
        if self.0.len() > SHOWN {
            write!(f, " and {} more", self.0.len() - SHOWN)?;
        }
        Ok(())
    }
}

/// A short list of edges (vertex index pairs) for error messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EdgeList(pub Vec<(u32, u32)>);

impl fmt::Display for EdgeList {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        const SHOWN: usize = 8;
        let shown: Vec<String> = self.0.iter().take(SHOWN).map(|(a, b)| format!("{a}-{b}")).collect();
        write!(f, "[{}]", shown.join(", "))?;
        if self.0.len() > SHOWN {
            write!(f, " and {} more", self.0.len() - SHOWN)?;
        }
        Ok(())
    }
}

/// Everything that can be wrong with the input of a field primitive.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FieldError {
    /// The mesh has no vertices or no triangles.
    #[error("mesh `{mesh}` is empty ({vertices} vertices, {triangles} triangles)")]
    EmptyMesh {
        /// Name of the mesh, for the message.
        mesh: String,
        /// Number of vertices given.
        vertices: usize,
        /// Number of triangles given.
        triangles: usize,
    },
    /// A coordinate or parameter is NaN or infinite.
    #[error("{what} is not finite (NaN or infinite) at index {index} of `{mesh}`")]
    NonFinite {
        /// Name of the mesh or primitive.
        mesh: String,
        /// Which quantity (vertex position, centre, attribute, ...).
        what: &'static str,
        /// Index of the offending item.
        index: usize,
    },
    /// A triangle refers to a vertex that does not exist.
    #[error("triangle {triangle} of `{mesh}` refers to vertex {vertex}, but there are only {vertex_count}")]
    IndexOutOfRange {
        /// Name of the mesh.
        mesh: String,
        /// Triangle index.
        triangle: usize,
        /// The bad vertex index.
        vertex: u32,
        /// Number of vertices.
        vertex_count: usize,
    },
    /// Per-vertex attributes do not match the vertex count.
    #[error("mesh `{mesh}` has {vertices} vertices but {attributes} attribute records")]
    AttributeCount {
        /// Name of the mesh.
        mesh: String,
        /// Number of vertices.
        vertices: usize,
        /// Number of attribute records.
        attributes: usize,
    },
    /// Triangles with (near) zero area.
    #[error("mesh `{mesh}` has degenerate (zero-area) triangles {triangles}")]
    DegenerateTriangles {
        /// Name of the mesh.
        mesh: String,
        /// Offending triangles.
        triangles: IndexList,
    },
    /// Edges used by only one triangle: the mesh is not closed.
    #[error("mesh `{mesh}` is open: boundary edges {edges}")]
    OpenMesh {
        /// Name of the mesh.
        mesh: String,
        /// Boundary edges.
        edges: EdgeList,
    },
    /// Edges used by more than two triangles.
    #[error("mesh `{mesh}` is not manifold: edges shared by more than two triangles {edges}")]
    NonManifold {
        /// Name of the mesh.
        mesh: String,
        /// Offending edges.
        edges: EdgeList,
    },
    /// Neighbouring triangles traverse their shared edge in the same direction.
    #[error("mesh `{mesh}` is not consistently oriented at edges {edges}")]
    InconsistentOrientation {
        /// Name of the mesh.
        mesh: String,
        /// Offending edges.
        edges: EdgeList,
    },
    /// The mesh is closed and oriented but its normals point inwards.
    #[error("mesh `{mesh}` is inside out (winding number {winding:.3} around {centre}); reverse its triangles")]
    InsideOut {
        /// Name of the mesh.
        mesh: String,
        /// The centre the winding number was measured around.
        centre: DVec3,
        /// The measured winding number.
        winding: f64,
    },
    /// The skeletal point / blend centre is not inside the mesh.
    #[error("centre {index} at {centre} lies outside mesh `{mesh}` (winding number {winding:.3})")]
    CentreOutside {
        /// Name of the mesh.
        mesh: String,
        /// Index of the centre.
        index: usize,
        /// The centre.
        centre: DVec3,
        /// The measured winding number (1 inside, 0 outside).
        winding: f64,
    },
    /// Some rays from the centre leave the mesh more than once.
    #[error(
        "mesh `{mesh}` is not star-shaped from centre {index} at {centre}: triangles {triangles} face the centre or contain it in their plane"
    )]
    NotStarShaped {
        /// Name of the mesh.
        mesh: String,
        /// Index of the centre.
        index: usize,
        /// The centre.
        centre: DVec3,
        /// Triangles seen from behind (or edge-on) from the centre.
        triangles: IndexList,
    },
    /// The threshold is not strictly between 0 and 1.
    #[error("threshold {0} is outside (0, 1)")]
    InvalidThreshold(f64),
    /// A numeric parameter is out of its valid range.
    #[error("parameter `{name}` = {value} is invalid: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What the valid range is.
        reason: &'static str,
    },
    /// A list that must not be empty was empty.
    #[error("{0} must not be empty")]
    Empty(&'static str),
    /// An object's blend graph does not fit its primitives.
    #[error("blend graph of object `{object}`: {reason}")]
    BlendGraph {
        /// Name of the object.
        object: String,
        /// What is wrong.
        reason: String,
    },
    /// An index into a list of objects or primitives is out of range.
    #[error("{what} index {index} is out of range (there are {count})")]
    NoSuchItem {
        /// What was indexed.
        what: &'static str,
        /// The index.
        index: usize,
        /// How many exist.
        count: usize,
    },
}

/// Result alias of the field crate.
pub type Result<T> = std::result::Result<T, FieldError>;

/// Checks that a parameter is finite, naming it in the error.
pub(crate) fn check_finite(name: &'static str, value: f64) -> Result<()> {
    if value.is_finite() { Ok(()) } else { Err(FieldError::InvalidParameter { name, value, reason: "must be finite" }) }
}

/// Checks a threshold lies in (0, 1).
pub(crate) fn check_threshold(t: f64) -> Result<()> {
    if t.is_finite() && t > 0.0 && t < 1.0 { Ok(()) } else { Err(FieldError::InvalidThreshold(t)) }
}
