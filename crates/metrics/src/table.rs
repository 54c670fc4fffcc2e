//! Per-object and pooled score tables (LineMOD / LM-O / YCB-Video conventions).
//!
//! Input: one [`ObjectRecord`] per ground-truth instance, holding its ADD and ADD-S
//! (metres, ∞ for a missing estimate). For a set of records (one object, or all):
//!
//! - `add_mean_m`, `adi_mean_m`: means over the finite entries (`None` when none);
//! - `ad_recall_pct`: `100·|{i : ADD(-S)ᵢ < k·diameterᵢ}| / n`, where ADD(-S) is ADD-S for
//!   symmetric objects and ADD otherwise (DenseFusion `eval_linemod.py`, k = 0.1);
//! - `adi_auc_pct`, `add_auc_pct`: [`crate::ycb_auc`] with the 0.1 m maximum;
//! - `adi_below_2cm_pct`: `100·recall(ADD-S, 0.02 m)` (strict `<`, as the toolbox).
//!
//! [`Table`] holds one row per object (ascending id), their unweighted **mean** over
//! objects (the `count` is the total), and the pooled **ALL** row over every instance.
//!
//! ```
//! use bipose_metrics::table::{build_table, ObjectRecord};
//! let r = |obj_id, add_m| ObjectRecord { obj_id, add_m, adi_m: add_m / 2.0, symmetric: false, diameter_m: 0.1 };
//! // Object 1: ADD 5 mm and 20 mm against 0.1·100 mm = 10 mm → 50 %; object 2: 1 mm → 100 %.
//! let t = build_table(&[r(1, 0.005), r(1, 0.02), r(2, 0.001)], 0.1);
//! assert!((t.rows[0].ad_recall_pct - 50.0).abs() < 1e-9);
//! assert!((t.mean.ad_recall_pct - 75.0).abs() < 1e-9);      // (50 + 100) / 2
//! assert!((t.all.ad_recall_pct - 200.0 / 3.0).abs() < 1e-9); // 2 of 3 instances
//! ```

use crate::auc::{ycb_auc, YCB_AUC_MAX_M};
use crate::error::{MetricsError, Result};
use crate::recall::{recall, recall_with_thresholds};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The "< 2 cm" threshold of the YCB-Video toolbox, metres.
pub const BELOW_2CM_M: f64 = 0.02;

/// The errors of one ground-truth instance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ObjectRecord {
    /// BOP object id.
    pub obj_id: u32,
    /// ADD, metres (∞ for a missing estimate).
    pub add_m: f64,
    /// ADD-S, metres (∞ for a missing estimate).
    pub adi_m: f64,
    /// Whether ADD(-S) uses ADD-S for this object.
    pub symmetric: bool,
    /// Object diameter, metres.
    pub diameter_m: f64,
}

impl ObjectRecord {
    /// ADD(-S): ADD-S when symmetric, else ADD (metres).
    pub fn ad_m(&self) -> f64 {
        if self.symmetric {
            self.adi_m
        } else {
            self.add_m
        }
    }
}

/// One line of a [`Table`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableRow {
    /// The object id as text, or `"mean"` / `"ALL"`.
    pub label: String,
    /// The object id (`None` for the summary rows).
    pub obj_id: Option<u32>,
    /// Number of GT instances.
    pub count: usize,
    /// Instances without a finite ADD-S (missing estimates).
    pub n_missing: usize,
    /// Mean ADD over finite entries, metres.
    pub add_mean_m: Option<f64>,
    /// Mean ADD-S over finite entries, metres.
    pub adi_mean_m: Option<f64>,
    /// ADD(-S) < k·diameter, percent.
    pub ad_recall_pct: f64,
    /// ADD-S AUC (0.1 m), percent.
    pub adi_auc_pct: f64,
    /// ADD AUC (0.1 m), percent.
    pub add_auc_pct: f64,
    /// ADD(-S) AUC (0.1 m), percent: ADD-S for the symmetric objects, ADD for
    /// the others (PoseCNN's and DenseFusion's "ADD(-S) AUC" on YCB-Video).
    /// Absent in tables written before it existed.
    #[serde(default)]
    pub ad_auc_pct: f64,
    /// ADD-S < 2 cm, percent.
    pub adi_below_2cm_pct: f64,
}

/// Per-object rows plus the mean over objects and the pooled ALL row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table {
    /// The k of the `k·diameter` threshold.
    pub k_diameter: f64,
    /// The AUC maximum, metres (0.1).
    pub auc_max_m: f64,
    /// One row per object, ascending id.
    pub rows: Vec<TableRow>,
    /// Unweighted mean of the object rows (`count` and `n_missing` are totals).
    pub mean: TableRow,
    /// All instances pooled.
    pub all: TableRow,
}

fn finite_mean(values: impl Iterator<Item = f64>) -> Option<f64> {
    let (sum, n) = values
        .filter(|v| v.is_finite())
        .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| sum / n as f64)
}

fn row_of(label: String, obj_id: Option<u32>, recs: &[&ObjectRecord], k_diameter: f64) -> TableRow {
    let add: Vec<f64> = recs.iter().map(|r| r.add_m).collect();
    let adi: Vec<f64> = recs.iter().map(|r| r.adi_m).collect();
    let ad: Vec<f64> = recs.iter().map(|r| r.ad_m()).collect();
    let thresholds: Vec<f64> = recs.iter().map(|r| k_diameter * r.diameter_m).collect();
    TableRow {
        label,
        obj_id,
        count: recs.len(),
        n_missing: adi.iter().filter(|v| !v.is_finite()).count(),
        add_mean_m: finite_mean(add.iter().copied()),
        adi_mean_m: finite_mean(adi.iter().copied()),
        ad_recall_pct: 100.0 * recall_with_thresholds(&ad, &thresholds),
        adi_auc_pct: ycb_auc(&adi, YCB_AUC_MAX_M),
        add_auc_pct: ycb_auc(&add, YCB_AUC_MAX_M),
        ad_auc_pct: ycb_auc(&ad, YCB_AUC_MAX_M),
        adi_below_2cm_pct: 100.0 * recall(&adi, BELOW_2CM_M),
    }
}

fn mean_row(rows: &[TableRow]) -> TableRow {
    let n = rows.len().max(1) as f64;
    let avg = |f: fn(&TableRow) -> f64| rows.iter().map(f).sum::<f64>() / n;
    TableRow {
        label: "mean".into(),
        obj_id: None,
        count: rows.iter().map(|r| r.count).sum(),
        n_missing: rows.iter().map(|r| r.n_missing).sum(),
        add_mean_m: finite_mean(rows.iter().filter_map(|r| r.add_mean_m)),
        adi_mean_m: finite_mean(rows.iter().filter_map(|r| r.adi_mean_m)),
        ad_recall_pct: avg(|r| r.ad_recall_pct),
        adi_auc_pct: avg(|r| r.adi_auc_pct),
        add_auc_pct: avg(|r| r.add_auc_pct),
        ad_auc_pct: avg(|r| r.ad_auc_pct),
        adi_below_2cm_pct: avg(|r| r.adi_below_2cm_pct),
    }
}

/// Builds the table from per-instance records; `k_diameter` is usually 0.1.
///
/// # Shapes
/// - `records`: `[n_instances]`; the result has one row per distinct `obj_id`.
pub fn build_table(records: &[ObjectRecord], k_diameter: f64) -> Table {
    let mut by_obj: BTreeMap<u32, Vec<&ObjectRecord>> = BTreeMap::new();
    for r in records {
        by_obj.entry(r.obj_id).or_default().push(r);
    }
    let rows: Vec<TableRow> = by_obj
        .iter()
        .map(|(id, recs)| row_of(id.to_string(), Some(*id), recs, k_diameter))
        .collect();
    let all_refs: Vec<&ObjectRecord> = records.iter().collect();
    Table {
        k_diameter,
        auc_max_m: YCB_AUC_MAX_M,
        mean: mean_row(&rows),
        all: row_of("ALL".into(), None, &all_refs, k_diameter),
        rows,
    }
}

impl Table {
    /// A markdown table: means in mm, the rest in percent.
    pub fn to_markdown(&self) -> String {
        let mm =
            |v: Option<f64>| v.map_or_else(|| "-".to_string(), |m| format!("{:.2}", m * 1000.0));
        let mut s = String::new();
        let _ = writeln!(
            s,
            "| object | count | missing | ADD mean (mm) | ADD-S mean (mm) | ADD(-S) < {}d (%) | ADD-S AUC (%) | ADD AUC (%) | ADD(-S) AUC (%) | ADD-S < 2 cm (%) |",
            self.k_diameter
        );
        s.push_str("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
        for r in self.rows.iter().chain([&self.mean, &self.all]) {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
                r.label,
                r.count,
                r.n_missing,
                mm(r.add_mean_m),
                mm(r.adi_mean_m),
                r.ad_recall_pct,
                r.adi_auc_pct,
                r.add_auc_pct,
                r.ad_auc_pct,
                r.adi_below_2cm_pct
            );
        }
        s
    }

    /// Pretty-printed JSON.
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string_pretty(self).map_err(|source| MetricsError::Json {
            path: "<memory>".into(),
            source,
        })
    }

    /// Parses [`Table::to_json`] output.
    pub fn from_json(text: &str) -> Result<Self> {
        serde_json::from_str(text).map_err(|source| MetricsError::Json {
            path: "<memory>".into(),
            source,
        })
    }

    /// Writes the JSON atomically to `path`.
    pub fn write_json(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self).map_err(|source| MetricsError::Json {
            path: PathBuf::from(path),
            source,
        })?;
        bipose_geom::io::write_atomic(path, text.as_bytes()).map_err(|source| MetricsError::Io {
            path: path.to_path_buf(),
            source,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(obj_id: u32, add_m: f64, adi_m: f64, symmetric: bool) -> ObjectRecord {
        ObjectRecord {
            obj_id,
            add_m,
            adi_m,
            symmetric,
            diameter_m: 0.2,
        }
    }

    #[test]
    fn hand_case_table() {
        // Threshold 0.1·0.2 m = 20 mm.
        // Object 3 (asymmetric): ADD 10 mm ✓, 30 mm ✗ (its ADD-S 5 mm is not used).
        // Object 7 (symmetric): ADD-S 15 mm ✓, missing ✗.
        let records = [
            rec(7, 0.05, 0.015, true),
            rec(3, 0.01, 0.004, false),
            rec(3, 0.03, 0.005, false),
            rec(7, f64::INFINITY, f64::INFINITY, true),
        ];
        let t = build_table(&records, 0.1);
        assert_eq!(
            t.rows.iter().map(|r| r.obj_id).collect::<Vec<_>>(),
            vec![Some(3), Some(7)]
        );
        let (o3, o7) = (&t.rows[0], &t.rows[1]);
        assert_eq!(
            (o3.count, o3.n_missing, o7.count, o7.n_missing),
            (2, 0, 2, 1)
        );
        assert!((o3.ad_recall_pct - 50.0).abs() < 1e-9 && (o7.ad_recall_pct - 50.0).abs() < 1e-9);
        assert!((o3.add_mean_m.expect("finite") - 0.02).abs() < 1e-12);
        assert!(
            (o7.add_mean_m.expect("finite") - 0.05).abs() < 1e-12,
            "∞ is left out of the mean"
        );
        // ADD-S < 2 cm: object 3 both, object 7 one of two; pooled 3 of 4.
        assert!(
            (o3.adi_below_2cm_pct - 100.0).abs() < 1e-9
                && (o7.adi_below_2cm_pct - 50.0).abs() < 1e-9
        );
        assert!((t.all.adi_below_2cm_pct - 75.0).abs() < 1e-9);
        // Object 7 ADD-S AUC: n = 2, finite [.015]: (.015·.5 + .085·.5)·1000 = 50.
        assert!((o7.adi_auc_pct - 50.0).abs() < 1e-9);
        assert_eq!(t.all.count, 4);
        assert_eq!(t.mean.count, 4);
        assert!(
            (t.mean.ad_recall_pct - 50.0).abs() < 1e-9 && (t.all.ad_recall_pct - 50.0).abs() < 1e-9
        );
        let md = t.to_markdown();
        assert_eq!(md.lines().count(), 2 + 4);
        assert!(md.contains("| ALL | 4 | 1 |"));
    }

    #[test]
    fn json_round_trip_with_missing_means() {
        let t = build_table(
            &[
                rec(1, f64::INFINITY, f64::INFINITY, false),
                rec(2, 0.001, 0.001, false),
            ],
            0.1,
        );
        assert_eq!(t.rows[0].add_mean_m, None);
        let back = Table::from_json(&t.to_json().expect("serialise")).expect("parse");
        assert_eq!(back, t);
        let dir = bipose_testkit::ScratchDir::new("metrics-table");
        let p = dir.join("scores.json");
        t.write_json(&p).expect("write");
        let text = std::fs::read_to_string(&p).expect("read");
        assert_eq!(Table::from_json(&text).expect("parse"), t);
    }

    #[test]
    fn empty_input_gives_empty_table() {
        let t = build_table(&[], 0.1);
        assert!(t.rows.is_empty());
        assert_eq!(t.all.count, 0);
        assert_eq!(t.all.ad_recall_pct, 0.0);
        assert_eq!(t.mean.add_mean_m, None);
    }
}
