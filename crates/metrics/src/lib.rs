//! Pose-estimation metrics for bipose, named as bop_toolkit names them.
//!
//! - [`add`], [`adi`] (ADD-S through a KD-tree), [`adi_with_tree`], [`ad`] (ADD(-S));
//! - [`re`] (degrees), [`te`] (mm);
//! - [`recall()`] at a threshold, [`ycb_auc`] (YCB-Video VOCap AUC, 0.1 m);
//! - [`table`]: per-object / mean / pooled tables (ADD(-S) < k·d, AUCs, < 2 cm), JSON;
//! - [`csv`]: the BOP19 results CSV reader and writer;
//! - [`matching`] and [`evaluate`]: estimates to GT instances, per-instance records;
//! - [`bop19`]: the BOP Challenge 2019 evaluation (MSSD, MSPD, VSD, AR) as bop_toolkit.
//!
//! Units: poses and points in metres; `te` and the CSV translations in millimetres.
//! Tensor-free: depends on `bipose-geom` and, for the BOP files that [`bop19`] scores on,
//! `bipose-data`.
//!
//! ```
//! use bipose_metrics::{recall, ycb_auc};
//! let d = [0.0, 0.0, 0.5]; // two perfect, one far off
//! assert!((recall(&d, 0.02) - 2.0 / 3.0).abs() < 1e-12);
//! assert!((ycb_auc(&d, 0.1) - 200.0 / 3.0).abs() < 1e-9);
//! ```
#![deny(missing_docs)]

pub mod auc;
pub mod bop19;
pub mod csv;
pub mod distance;
pub mod error;
pub mod evaluate;
pub mod matching;
pub mod pose_error;
pub mod recall;
pub mod table;

pub use auc::{ycb_auc, YCB_AUC_MAX_M};
pub use distance::{ad, add, adi, adi_brute_force, adi_with_tree};
pub use error::{MetricsError, Result};
pub use pose_error::{re, te};
pub use recall::{recall, recall_with_thresholds};
