//! What reading a robot description lets pass and says: a texture that cannot be drawn, a
//! mesh left out under `allow_missing_meshes`. Each names the description and the link.

use std::fmt;

/// One warning of a robot description.
#[derive(Debug, Clone, PartialEq)]
pub struct Warning {
    /// The description, as errors name it (its path, or the built-in's name).
    pub source: String,
    pub link: String,
    pub kind: WarningKind,
}

/// What was let pass.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum WarningKind {
    /// A texture on a box, cylinder or sphere (textures are drawn on meshes only): the shape is
    /// drawn in its colour.
    TextureOnPrimitive { texture: String, shape: &'static str },
    /// A texture on a mesh without texture coordinates: drawn in its colour.
    TextureWithoutCoordinates { texture: String, mesh: String },
    /// The description's texture cannot be read.
    TextureUnreadable { mesh: String, error: String },
    /// The mesh file's own texture cannot be drawn.
    TextureUndrawable { mesh: String, error: String },
    /// A mesh file that cannot be found, left out (`robot.allow_missing_meshes`).
    MeshMissing { message: String },
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        let (source, link) = (&self.source, &self.link);
        match &self.kind {
            WarningKind::TextureOnPrimitive { texture, shape } => write!(
                f,
                "{source}: link '{link}': texture {texture} is drawn only on meshes with texture coordinates: this \
                 {shape} is drawn in its colour"
            ),
            WarningKind::TextureWithoutCoordinates { texture, mesh } => write!(
                f,
                "{source}: link '{link}': texture {texture} needs texture coordinates, which {mesh} lacks: drawn in \
                 its colour"
            ),
            WarningKind::TextureUnreadable { mesh, error } => {
                write!(f, "{source}: link '{link}': texture cannot be read ({error}): {mesh} is drawn in its colour")
            }
            WarningKind::TextureUndrawable { mesh, error } => {
                write!(f, "{source}: link '{link}': texture cannot be drawn ({error}): {mesh} is drawn in its colour")
            }
            WarningKind::MeshMissing { message } => {
                write!(f, "{source}: link '{link}' is drawn without its mesh: {message}")
            }
        }
    }
}
