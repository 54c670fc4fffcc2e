//! The synthetic BOP-format generator (issue W4).
