//! Predicted instance masks (`--masks`) shared by `bipose eval` and `bipose infer`: the
//! [`MaskProvider`] trait and [`open_masks`].

use crate::error::AppResult;
use bipose_data::{InstanceRef, Mask};

/// A source of predicted instance masks (`--masks`): BOP detections, a folder of masks, YCB-Video
/// label images.
pub trait MaskProvider: std::fmt::Debug + Send + Sync {
    /// The mask of object `key.obj_id` in image `(key.scene_id, key.im_id)` of size
    /// `width`×`height`, or `None` when the source has no detection of it (a failure).
    fn mask(&self, key: &InstanceRef, width: u32, height: u32) -> AppResult<Option<Mask>>;
    /// One line for the tables: which masks these are.
    fn describe(&self) -> String;
}

impl MaskProvider for bipose_data::PredictedMasks {
    fn mask(&self, key: &InstanceRef, width: u32, height: u32) -> AppResult<Option<Mask>> {
        Ok(bipose_data::PredictedMasks::mask(
            self,
            key.scene_id,
            key.im_id,
            key.obj_id,
            width,
            height,
        )?)
    }

    fn describe(&self) -> String {
        bipose_data::PredictedMasks::describe(self)
    }
}

/// The mask source of `--masks SPEC` (`gt`, `folder:<dir>`, `detections:<file.json>`,
/// `ycb-labels:<dir>`; see `bipose_data::predicted`): `None` for `gt` (the layout's own masks).
pub fn open_masks(spec: &str) -> AppResult<Option<std::sync::Arc<dyn MaskProvider>>> {
    let spec = bipose_data::MaskSourceSpec::parse(spec)?;
    if spec.is_gt() {
        return Ok(None);
    }
    Ok(Some(std::sync::Arc::new(
        bipose_data::PredictedMasks::open(&spec)?,
    )))
}
