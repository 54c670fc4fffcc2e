//! Re-exports the library's procedural samples for the tests.
#![allow(unused_imports)]
pub use bipose_model::synthetic::{object, pose, sample, AXES};
