//! Submissions so far, and batching: frames recorded into one command buffer and handed to the
//! GPU together.

use super::targets::ViewId;

/// What was submitted, and batching (see [`Renderer::set_batching`]).
pub(super) struct Queue {
    /// Submissions so far: the clock of `WindowSurface::last_used`.
    pub(super) submissions: u64,
    /// Batching on: the commands recorded since the last flush, and the read-back buffers
    /// (surface, slot) they fill.
    pub(super) on: bool,
    pub(super) open: Option<(wgpu::CommandEncoder, Vec<(usize, usize)>)>,
    /// The serial of the last submission handed to the GPU.
    pub(super) flushed: u64,
    /// Where the next frame's instances go in `instances` (past a batch's earlier frames'),
    /// and the views in the batch being recorded.
    pub(super) instance_base: usize,
    pub(super) views: Vec<ViewId>,
}
