//! The simulated tabletop world: object catalog, placement, camera, CPU renderer.

pub mod camera;

pub use camera::{Camera, Intrinsics};
