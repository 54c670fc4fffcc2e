//! The synthetic BOP-format generator (issue W4).

pub mod config;
pub mod error;
pub mod model_info;
pub mod models;
pub mod primitives;
pub mod procedural;
pub mod raster;
pub mod seed;

pub use error::SynthError;
pub mod background;
pub mod frame;
pub mod noise;
pub mod shading;
pub mod viewpoint;
pub mod io;
pub mod dataset;
pub mod masks;
