//! BOP-format datasets (lm, lmo, ycbv and any other BOP dataset).

pub mod json;
