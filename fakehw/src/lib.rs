//! fakehw
pub mod camera;
pub mod world;
