//! Headless wgpu rendering of the scene from the eye-in-hand cameras (and an optional external
//! camera): device selection from the environment, instanced unit meshes with simple lighting and
//! procedural materials, off-screen targets read back with the row padding stripped, and the
//! sensor model (pixel noise) applied to what the vision stage sees.
//!
//! It knows the camera model (to build the exact pinhole projection in clip space) and nothing of vision or
//! control: it draws a [`Scene`] handed to it and returns pixels.

mod config;
pub mod depth;
mod device;
mod error;
pub mod light;
mod mesh;
mod overlay;
mod renderer;
mod scene;
pub mod sensor;

pub use config::{PixelFormat, RenderConfig};
pub use device::{open, share_cores_with_lavapipe, AdapterChoice, Gpu};
pub use error::RenderError;
pub use light::{Finish, Light, LightKind};
pub use renderer::{Renderer, Submission, ViewId};
pub use scene::{Finishes, Material, Scene, SceneObject, Shape, TableTexture};
