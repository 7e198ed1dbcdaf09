//! Vision: the cube's top-face corners from gray pixels at sub-pixel accuracy, corner 0 told
//! apart by the face's mark, left–right matching on the rectified rig, and depth from disparity.
//!
//! Pure image processing on `image::GrayImage` buffers (and, from a sensor deeper than 8 bits,
//! its 16-bit digital numbers beside them): no rendering, no control. Every failure is a typed
//! outcome with its reason; the detector never invents a corner.

mod contours;
pub mod corners;
pub mod source;
pub mod stereo;
pub mod tags;

pub use corners::{CornerDetector, DetectionFailure, DetectorConfig, Gray16Image, LevelImage, Levels, Quad};
pub use source::{Deep, FeatureSource, IdealSource, ImageWindow, PixelPipeline, StereoMeasurement, Truth};
pub use stereo::{match_stereo, MatchFailure, RowTolerance, StereoMatch};
