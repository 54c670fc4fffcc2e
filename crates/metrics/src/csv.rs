//! The BOP19 pose-results CSV (bop_toolkit `inout.save_bop_results` / `load_bop_results`).
//!
//! Format: the header `scene_id,im_id,obj_id,score,R,t,time`, then one estimate per line
//! with exactly 7 comma-separated fields: three non-negative integer ids, a score, `R` as
//! 9 space-separated floats (row-major, model → camera), `t` as 3 space-separated floats
//! in **millimetres**, and the run time in seconds for the whole image (−1 if unknown).
//! All estimates of one image `(scene_id, im_id)` must carry the same time within
//! [`TIME_TOLERANCE_S`]. Inside bipose `t` is in metres: ×1000 on writing, /1000 on reading.
//!
//! The reader accepts the header on line 1 (as bop_toolkit does, which also accepts a
//! file without it) and checks every field; an error names the 1-based line number and
//! the field. Blank lines are errors (bop_toolkit rejects them too), except that the
//! final newline is optional.
//!
//! ```
//! use bipose_geom::ModelToCamera;
//! use bipose_metrics::csv::{format_bop_csv, parse_bop_csv, BopEstimate};
//! use nalgebra::{Matrix3, Vector3};
//! let row = BopEstimate {
//!     scene_id: 2, im_id: 3, obj_id: 1, score: 0.9,
//!     pose: ModelToCamera::new(Matrix3::identity(), Vector3::new(0.1, 0.0, 1.0)), time: 0.5,
//! };
//! let text = format_bop_csv(&[row]).unwrap();
//! assert_eq!(text, "scene_id,im_id,obj_id,score,R,t,time\n2,3,1,0.9,1 0 0 0 1 0 0 0 1,100 0 1000,0.5\n");
//! let back = parse_bop_csv(&text, std::path::Path::new("<memory>")).unwrap();
//! assert!((back[0].pose.cam_t_model - row.pose.cam_t_model).norm() < 1e-12);
//! ```

use crate::error::{MetricsError, Result};
use bipose_geom::ModelToCamera;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The header line, byte for byte.
pub const HEADER: &str = "scene_id,im_id,obj_id,score,R,t,time";

/// Largest allowed spread of the times of one image's estimates, seconds.
pub const TIME_TOLERANCE_S: f64 = 0.001;

/// One pose estimate of the results file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BopEstimate {
    /// BOP scene id.
    pub scene_id: u32,
    /// BOP image id.
    pub im_id: u32,
    /// BOP object id.
    pub obj_id: u32,
    /// Confidence; higher is better.
    pub score: f64,
    /// The estimated pose (t in metres).
    pub pose: ModelToCamera,
    /// Seconds spent on the whole image (−1 if unknown).
    pub time: f64,
}

fn csv_err(path: &Path, line: usize, field: &'static str, detail: String) -> MetricsError {
    MetricsError::Csv {
        path: path.to_path_buf(),
        line,
        field,
        detail,
    }
}

/// Checks that all estimates of each image share one time; `lines[i]` is the line of `rows[i]`.
fn check_times(rows: &[BopEstimate], lines: &[usize], path: &Path) -> Result<()> {
    let mut first: HashMap<(u32, u32), (f64, usize)> = HashMap::new();
    for (row, &line) in rows.iter().zip(lines) {
        let (t0, line0) = *first
            .entry((row.scene_id, row.im_id))
            .or_insert((row.time, line));
        if (row.time - t0).abs() > TIME_TOLERANCE_S {
            return Err(csv_err(
                path,
                line,
                "time",
                format!(
                    "image (scene {}, im {}) has time {t0} on line {line0} but {} here; all estimates \
                     of one image must share one time (±{TIME_TOLERANCE_S} s)",
                    row.scene_id, row.im_id, row.time
                ),
            ));
        }
    }
    Ok(())
}

/// Formats rows as the BOP19 CSV (header included, one `\n`-terminated line per row).
/// Errors on a non-finite score, pose or time, or inconsistent times within an image;
/// the `line` of such an error is where the row would be (row `i` → line `i + 2`).
pub fn format_bop_csv(rows: &[BopEstimate]) -> Result<String> {
    let path = Path::new("<memory>");
    let lines: Vec<usize> = (0..rows.len()).map(|i| i + 2).collect();
    let mut out = String::with_capacity(64 + rows.len() * 160);
    out.push_str(HEADER);
    out.push('\n');
    for (row, &line) in rows.iter().zip(&lines) {
        if !row.score.is_finite() {
            return Err(csv_err(
                path,
                line,
                "score",
                format!("expected a finite score, got {}", row.score),
            ));
        }
        if !row.pose.cam_r_model.iter().all(|v| v.is_finite()) {
            return Err(csv_err(
                path,
                line,
                "R",
                "expected 9 finite values, got a non-finite entry".into(),
            ));
        }
        // The file holds t in mm (t·1000): check the written values, since a
        // finite t above f64::MAX / 1000 m becomes ∞ in mm.
        let (_, t_mm) = row.pose.to_bop_mm();
        if !t_mm.iter().all(|v| v.is_finite()) {
            return Err(csv_err(
                path,
                line,
                "t",
                format!(
                    "expected 3 values finite in mm, got {:?} m",
                    row.pose.cam_t_model.as_slice()
                ),
            ));
        }
        if !row.time.is_finite() {
            return Err(csv_err(
                path,
                line,
                "time",
                format!("expected a finite time, got {}", row.time),
            ));
        }
        let (r, t) = row.pose.to_bop_mm();
        let join = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x}"))
                .collect::<Vec<_>>()
                .join(" ")
        };
        // Writing into a String cannot fail.
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{}",
            row.scene_id,
            row.im_id,
            row.obj_id,
            row.score,
            join(&r),
            join(&t),
            row.time
        );
    }
    check_times(rows, &lines, path)?;
    Ok(out)
}

fn parse_id(s: &str, path: &Path, line: usize, field: &'static str) -> Result<u32> {
    s.trim().parse::<u32>().map_err(|e| {
        csv_err(
            path,
            line,
            field,
            format!("expected a non-negative integer, got {s:?} ({e})"),
        )
    })
}

fn parse_float(s: &str, path: &Path, line: usize, field: &'static str) -> Result<f64> {
    let v = s.trim().parse::<f64>().map_err(|e| {
        csv_err(
            path,
            line,
            field,
            format!("expected a number, got {s:?} ({e})"),
        )
    })?;
    if !v.is_finite() {
        return Err(csv_err(
            path,
            line,
            field,
            format!("expected a finite number, got {s:?}"),
        ));
    }
    Ok(v)
}

fn parse_floats<const N: usize>(
    s: &str,
    path: &Path,
    line: usize,
    field: &'static str,
) -> Result<[f64; N]> {
    let parts: Vec<&str> = s.split_whitespace().collect();
    if parts.len() != N {
        return Err(csv_err(
            path,
            line,
            field,
            format!(
                "expected {N} space-separated numbers, got {} in {s:?}",
                parts.len()
            ),
        ));
    }
    let mut out = [0.0; N];
    for (o, p) in out.iter_mut().zip(parts) {
        *o = parse_float(p, path, line, field)?;
    }
    Ok(out)
}

/// Parses BOP19 CSV text; `path` only labels errors.
///
/// # Shapes
/// Returns one [`BopEstimate`] per data line, in file order.
pub fn parse_bop_csv(text: &str, path: &Path) -> Result<Vec<BopEstimate>> {
    let mut rows = Vec::new();
    let mut lines = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        if line == 1 && raw.trim() == HEADER {
            continue;
        }
        let fields: Vec<&str> = raw.split(',').collect();
        if fields.len() != 7 {
            return Err(csv_err(
                path,
                line,
                "line",
                format!(
                    "expected 7 comma-separated fields ({HEADER}), got {} in {raw:?}",
                    fields.len()
                ),
            ));
        }
        let r = parse_floats::<9>(fields[4], path, line, "R")?;
        let t = parse_floats::<3>(fields[5], path, line, "t")?;
        rows.push(BopEstimate {
            scene_id: parse_id(fields[0], path, line, "scene_id")?,
            im_id: parse_id(fields[1], path, line, "im_id")?,
            obj_id: parse_id(fields[2], path, line, "obj_id")?,
            score: parse_float(fields[3], path, line, "score")?,
            pose: ModelToCamera::new(
                Matrix3::from_row_slice(&r),
                Vector3::new(t[0], t[1], t[2]) / 1000.0,
            ),
            time: parse_float(fields[6], path, line, "time")?,
        });
        lines.push(line);
    }
    check_times(&rows, &lines, path)?;
    Ok(rows)
}

/// Writes `rows` to `path` atomically (temp file + rename); see [`format_bop_csv`].
pub fn write_bop_csv(path: &Path, rows: &[BopEstimate]) -> Result<()> {
    let text = format_bop_csv(rows).map_err(|e| match e {
        MetricsError::Csv {
            line,
            field,
            detail,
            ..
        } => MetricsError::Csv {
            path: path.to_path_buf(),
            line,
            field,
            detail,
        },
        other => other,
    })?;
    bipose_geom::io::write_atomic(path, text.as_bytes()).map_err(|source| MetricsError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads and validates a BOP19 results CSV.
pub fn read_bop_csv(path: &Path) -> Result<Vec<BopEstimate>> {
    let text = std::fs::read_to_string(path).map_err(|source| MetricsError::Io {
        path: PathBuf::from(path),
        source,
    })?;
    parse_bop_csv(&text, path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use bipose_geom::rotation::random_rotation;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_rows(rng: &mut ChaCha8Rng, n: usize) -> Vec<BopEstimate> {
        (0..n)
            .map(|i| {
                let im_id = (i / 3) as u32;
                BopEstimate {
                    scene_id: 48 + (i % 2) as u32,
                    im_id,
                    obj_id: rng.random_range(1..22),
                    score: rng.random_range(0.0..1.0),
                    pose: ModelToCamera::new(
                        random_rotation(rng),
                        Vector3::new(
                            rng.random_range(-0.3..0.3),
                            rng.random_range(-0.3..0.3),
                            rng.random_range(0.3..1.5),
                        ),
                    ),
                    time: 0.25 + im_id as f64,
                }
            })
            .collect()
    }

    #[test]
    fn round_trip_through_a_file() {
        let mut rng = ChaCha8Rng::seed_from_u64(71);
        let rows = random_rows(&mut rng, 200);
        let dir = bipose_testkit::ScratchDir::new("metrics-csv");
        let path = dir.join("est_lmo-test.csv");
        write_bop_csv(&path, &rows).expect("write");
        let text = std::fs::read_to_string(&path).expect("read back");
        assert!(text.starts_with("scene_id,im_id,obj_id,score,R,t,time\n"));
        assert!(text.lines().skip(1).all(|l| l.split(',').count() == 7));
        let back = read_bop_csv(&path).expect("read");
        assert_eq!(back.len(), rows.len());
        for (a, b) in rows.iter().zip(&back) {
            assert_eq!(
                (a.scene_id, a.im_id, a.obj_id),
                (b.scene_id, b.im_id, b.obj_id)
            );
            assert!((a.score - b.score).abs() < 1e-15 && (a.time - b.time).abs() < 1e-15);
            assert!((a.pose.cam_r_model - b.pose.cam_r_model).abs().max() < 1e-15);
            assert!((a.pose.cam_t_model - b.pose.cam_t_model).norm() < 1e-12);
        }
    }

    #[test]
    fn reader_names_line_and_field() {
        let p = Path::new("x.csv");
        let good = "2,3,1,1.0,1 0 0 0 1 0 0 0 1,1 2 3,1.0";
        let cases: [(&str, usize, &str); 9] = [
            ("2,3,1,1.0,1 0 0 0 1 0 0 0 1,1 2 3", 2, "line"),
            ("-2,3,1,1.0,1 0 0 0 1 0 0 0 1,1 2 3,1.0", 2, "scene_id"),
            ("2,x,1,1.0,1 0 0 0 1 0 0 0 1,1 2 3,1.0", 2, "im_id"),
            ("2,3,1.5,1.0,1 0 0 0 1 0 0 0 1,1 2 3,1.0", 2, "obj_id"),
            ("2,3,1,nan,1 0 0 0 1 0 0 0 1,1 2 3,1.0", 2, "score"),
            ("2,3,1,1.0,1 0 0 0 1 0 0 0,1 2 3,1.0", 2, "R"),
            ("2,3,1,1.0,1 0 0 0 1 0 0 0 1,1 2 q,1.0", 2, "t"),
            ("2,3,1,1.0,1 0 0 0 1 0 0 0 1,1 2 3,", 2, "time"),
            ("2,3,1,1.0,1 0 0 0 1 0 0 0 1,1 2 3,1.5", 3, "time"),
        ];
        for (i, (bad, want_line, want_field)) in cases.iter().enumerate() {
            // The last case is only wrong next to `good`: same image, other time.
            let text = if i == 8 {
                format!("{HEADER}\n{good}\n{bad}\n")
            } else {
                format!("{HEADER}\n{bad}\n")
            };
            match parse_bop_csv(&text, p) {
                Err(MetricsError::Csv { line, field, .. }) => {
                    assert_eq!((line, field), (*want_line, *want_field), "case {bad}")
                }
                other => panic!("case {bad}: expected a CSV error, got {other:?}"),
            }
        }
        // A blank line in the middle is an error; header-less files and \r\n are fine.
        assert!(parse_bop_csv(&format!("{HEADER}\n\n{good}\n"), p).is_err());
        assert_eq!(
            parse_bop_csv(&format!("{good}\r\n{good}"), p)
                .expect("ok")
                .len(),
            2
        );
        // Times within 1 ms are one time.
        let near = "2,3,1,1.0,1 0 0 0 1 0 0 0 1,1 2 3,1.0009";
        assert_eq!(
            parse_bop_csv(&format!("{good}\n{near}\n"), p)
                .expect("ok")
                .len(),
            2
        );
    }

    #[test]
    fn writer_rejects_bad_rows() {
        let mut rng = ChaCha8Rng::seed_from_u64(72);
        let mut rows = random_rows(&mut rng, 4);
        rows[2].pose.cam_t_model.z = f64::INFINITY;
        assert!(matches!(
            format_bop_csv(&rows),
            Err(MetricsError::Csv {
                line: 4,
                field: "t",
                ..
            })
        ));
        let mut rows = random_rows(&mut rng, 4);
        rows[2].time += 0.5; // rows 0 and 2 are image (48, 0)
        assert!(matches!(
            format_bop_csv(&rows),
            Err(MetricsError::Csv {
                line: 4,
                field: "time",
                ..
            })
        ));
    }

    #[test]
    fn real_bop_results_read_without_error() {
        // Skips without `../shared/data`, fails instead under `BIPOSE_REQUIRE_DATA=1`.
        let Some(dir) = bipose_testkit::shared_data("bop-results") else {
            return;
        };
        let entries = std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "csv"))
            .collect();
        files.sort();
        assert!(!files.is_empty());
        for f in &files {
            let rows = read_bop_csv(f).unwrap_or_else(|e| panic!("{e}"));
            let name = f
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            // One estimate per line after the header (the files have no final newline;
            // SOURCE.md's counts are one lower, i.e. `wc -l` minus the header).
            let text = std::fs::read_to_string(f).expect("readable");
            assert_eq!(
                rows.len(),
                text.split('\n').filter(|l| !l.is_empty()).count() - 1,
                "{name}"
            );
            assert!(rows.len() > 1000, "{name}");
            let mut worst: f64 = 0.0;
            for r in &rows {
                let ortho = (r.pose.cam_r_model.transpose() * r.pose.cam_r_model
                    - Matrix3::identity())
                .abs()
                .max();
                worst = worst.max(ortho);
                // Depths of 0.17–6.5 m: the millimetres were converted.
                assert!(
                    r.pose.cam_t_model.z > 0.1 && r.pose.cam_t_model.z < 10.0,
                    "{name}: t in metres"
                );
            }
            // Measured here: max |RᵀR − I| ≈ 9.4e-3 in the LM-O GT file (its source
            // rotations are not quite orthonormal), ≈ 6e-7 in the float32 method
            // outputs. The reader keeps the rotations as written.
            eprintln!("{name}: {} rows, max |RᵀR − I| = {worst:e}", rows.len());
            assert!(worst < 2e-2, "{name}: R far from a rotation ({worst})");
            // Re-writing and re-reading the real rows keeps them.
            let again = parse_bop_csv(
                &format_bop_csv(&rows).expect("format"),
                Path::new("<memory>"),
            )
            .expect("parse");
            assert_eq!(again.len(), rows.len());
            assert!(again
                .iter()
                .zip(&rows)
                .all(|(a, b)| (a.pose.cam_t_model - b.pose.cam_t_model).norm() < 1e-12));
        }
    }
}
