//! BOP detection / segmentation results: the JSON files in which the BOP challenge
//! distributes its default detections (one list for a whole dataset split).
//!
//! ```json
//! [{"scene_id": 48, "image_id": 1, "category_id": 8, "score": 0.97,
//!   "bbox": [312.1, 200.5, 80.0, 64.25],
//!   "segmentation": {"size": [480, 640], "counts": "…"}, "time": 0.21}, …]
//! ```
//!
//! - `category_id` is the object id; `image_id` may also be spelt `im_id`.
//! - `bbox` is `[x, y, w, h]` in pixels (floats, top-left corner and size).
//! - `segmentation` is a COCO RLE ([`super::rle`]): `size` is `[h, w]`, `counts` a
//!   compressed string or a list of run lengths. It may be absent or `null`: the mask is
//!   then the bbox rectangle, every pixel the box touches (`u` in
//!   `⌊x⌋ .. ⌈x + w⌉`, `v` in `⌊y⌋ .. ⌈y + h⌉`, clipped to the image).
//! - `time` (seconds) is optional; other keys are ignored.
//!
//! For each `(scene_id, image_id, category_id)` only the detection with the highest `score`
//! is kept (the first in the file on a tie). Every entry is checked when the file is read
//! (types, finite score and bbox, `size` within [`crate::limits::MAX_IMAGE_SIDE`], counts
//! decoding to exactly `h·w` pixels), and the list length is bounded by
//! [`crate::limits::MAX_DETECTIONS`]; an error names the file and the entry index
//! (0-based). `size` is checked against the frame when a mask is asked for.

use std::cell::Cell;
use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::de::{DeserializeSeed, Deserializer, IgnoredAny, SeqAccess, Visitor};
use serde::Deserialize;

use super::rle::{check_size, Rle};
use crate::error::{read_bytes, DataError};
use crate::frame::Mask;
use crate::limits::MAX_DETECTIONS;

/// One detection as kept in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// 0-based index of the entry in the file's list (for error messages).
    pub entry: usize,
    /// Scene id.
    pub scene_id: u32,
    /// Image id.
    pub im_id: u32,
    /// Object id (`category_id`).
    pub obj_id: u32,
    /// Detector confidence.
    pub score: f64,
    /// `[x, y, w, h]`, pixels.
    pub bbox: [f64; 4],
    /// The decoded runs, `None` for a bbox-only detection.
    pub rle: Option<Rle>,
    /// Detection time, seconds, when given.
    pub time: Option<f64>,
}

impl Detection {
    /// The mask in a `width × height` frame: the RLE (whose `size` must be
    /// `[height, width]`) or the bbox rectangle; `None` when it has no pixel.
    /// `path` names the file in the error.
    pub fn mask(&self, path: &Path, width: u32, height: u32) -> Result<Option<Mask>, DataError> {
        let mask = match &self.rle {
            Some(rle) => {
                if (rle.height, rle.width) != (height, width) {
                    return Err(DataError::Field {
                        path: path.to_path_buf(),
                        field: format!("[{}].segmentation.size", self.entry),
                        expected: format!("[{height}, {width}] ([h, w] of the frame asked for)"),
                        got: format!("[{}, {}]", rle.height, rle.width),
                    });
                }
                rle.to_mask()
            }
            None => bbox_mask(&self.bbox, width, height),
        };
        Ok((mask.count() > 0).then_some(mask))
    }
}

/// The pixels a box `[x, y, w, h]` touches, clipped to `width × height`.
pub fn bbox_mask(bbox: &[f64; 4], width: u32, height: u32) -> Mask {
    let [x, y, w, h] = *bbox;
    // Clamping in f64 first makes every cast exact (∞ and huge values included).
    let span = |lo: f64, len: f64, side: u32| {
        let s = f64::from(side);
        (
            lo.floor().clamp(0.0, s) as usize,
            (lo + len).ceil().clamp(0.0, s) as usize,
        )
    };
    let (u0, u1) = span(x, w, width);
    let (v0, v1) = span(y, h, height);
    let mut m = Mask::empty(width, height);
    for v in v0..v1 {
        let row = v * width as usize;
        m.pixels[row + u0..row + u1.max(u0)].fill(true);
    }
    m
}

/// A detections file: the best detection of each (scene, image, object).
#[derive(Debug, Clone)]
pub struct Detections {
    path: PathBuf,
    entries: usize,
    best: HashMap<(u32, u32, u32), Detection>,
}

#[derive(Deserialize)]
struct RawDetection {
    scene_id: u32,
    #[serde(alias = "im_id")]
    image_id: u32,
    category_id: u32,
    score: f64,
    bbox: [f64; 4],
    #[serde(default)]
    segmentation: Option<RawSegmentation>,
    #[serde(default)]
    time: Option<f64>,
}

#[derive(Deserialize)]
struct RawSegmentation {
    size: [u64; 2],
    counts: RawCounts,
}

/// `counts`: a compressed string or a list of run lengths.
enum RawCounts {
    Compressed(String),
    Runs(Vec<u32>),
}

impl<'de> Deserialize<'de> for RawCounts {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = RawCounts;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a compressed RLE string or a list of run lengths")
            }
            fn visit_str<E: serde::de::Error>(self, s: &str) -> Result<RawCounts, E> {
                Ok(RawCounts::Compressed(s.to_string()))
            }
            fn visit_string<E: serde::de::Error>(self, s: String) -> Result<RawCounts, E> {
                Ok(RawCounts::Compressed(s))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<RawCounts, A::Error> {
                let mut runs = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(4096));
                while let Some(c) = seq.next_element::<u32>()? {
                    runs.push(c);
                }
                Ok(RawCounts::Runs(runs))
            }
        }
        d.deserialize_any(V)
    }
}

/// Where the list parser is: the entry being read, and whether the limit was hit.
#[derive(Default)]
struct Progress {
    entry: Cell<Option<usize>>,
    too_many: Cell<bool>,
}

struct ListSeed<'a> {
    progress: &'a Progress,
    max: usize,
}

impl<'de> DeserializeSeed<'de> for ListSeed<'_> {
    type Value = Vec<RawDetection>;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for ListSeed<'_> {
    type Value = Vec<RawDetection>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a JSON list of detections")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(4096));
        loop {
            let i = out.len();
            self.progress.entry.set(Some(i));
            if i == self.max {
                if seq.next_element::<IgnoredAny>()?.is_some() {
                    self.progress.too_many.set(true);
                    return Err(serde::de::Error::custom("too many detections"));
                }
                break;
            }
            match seq.next_element::<RawDetection>()? {
                Some(d) => out.push(d),
                None => break,
            }
        }
        self.progress.entry.set(None);
        Ok(out)
    }
}

impl Detections {
    /// Reads a detections file (module doc).
    ///
    /// # Errors
    /// [`DataError::Missing`] / [`DataError::Io`]; [`DataError::Json`] for bytes that are
    /// not JSON (truncated, syntax); [`DataError::Field`] naming `[entry]` for an entry of
    /// the wrong shape or with a bad value, or `list length` above
    /// [`crate::limits::MAX_DETECTIONS`]; [`DataError::Rle`] for a `size` or `counts` that
    /// does not decode.
    pub fn read(path: &Path) -> Result<Self, DataError> {
        let bytes = read_bytes(path, "detections JSON")?;
        Self::parse(&bytes, path)
    }

    /// [`Detections::read`] on bytes already in memory; `path` names the file in errors.
    pub fn parse(bytes: &[u8], path: &Path) -> Result<Self, DataError> {
        Self::parse_with_limit(bytes, path, MAX_DETECTIONS)
    }

    fn parse_with_limit(bytes: &[u8], path: &Path, max: usize) -> Result<Self, DataError> {
        let progress = Progress::default();
        let mut de = serde_json::Deserializer::from_slice(bytes);
        let raw = ListSeed {
            progress: &progress,
            max,
        }
        .deserialize(&mut de)
            .and_then(|v| de.end().map(|()| v))
            .map_err(|e| {
                if progress.too_many.get() {
                    return DataError::Field {
                        path: path.to_path_buf(),
                        field: "list length".into(),
                        expected: format!(
                            "at most {max} detections (bipose_data::limits::MAX_DETECTIONS)"
                        ),
                        got: "more".into(),
                    };
                }
                match progress.entry.get() {
                    Some(i) if e.is_data() => DataError::Field {
                        path: path.to_path_buf(),
                        field: format!("[{i}]"),
                        expected: "a detection {scene_id, image_id, category_id, score, \
                                   bbox: [x, y, w, h], segmentation?: {size: [h, w], counts}, time?}"
                            .into(),
                        got: e.to_string(),
                    },
                    _ => DataError::Json {
                        path: path.to_path_buf(),
                        source: e,
                    },
                }
            })?;
        let entries = raw.len();
        let mut best: HashMap<(u32, u32, u32), Detection> = HashMap::new();
        for (i, r) in raw.into_iter().enumerate() {
            let d = check_entry(path, i, r)?;
            let key = (d.scene_id, d.im_id, d.obj_id);
            match best.get(&key) {
                Some(b) if b.score >= d.score => {}
                _ => {
                    best.insert(key, d);
                }
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            entries,
            best,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Entries in the file.
    pub fn entries(&self) -> usize {
        self.entries
    }

    /// Detections kept (one per scene, image and object).
    pub fn kept(&self) -> usize {
        self.best.len()
    }

    /// Kept detections without `segmentation` (their mask is the bbox rectangle).
    pub fn bbox_only(&self) -> usize {
        self.best.values().filter(|d| d.rle.is_none()).count()
    }

    /// The best detection of object `obj_id` in image `(scene_id, im_id)`.
    pub fn get(&self, scene_id: u32, im_id: u32, obj_id: u32) -> Option<&Detection> {
        self.best.get(&(scene_id, im_id, obj_id))
    }

    /// Every kept detection, in no particular order.
    pub fn iter(&self) -> impl Iterator<Item = &Detection> {
        self.best.values()
    }
}

fn check_entry(path: &Path, i: usize, r: RawDetection) -> Result<Detection, DataError> {
    let field = |name: &str, expected: &str, got: String| DataError::Field {
        path: path.to_path_buf(),
        field: format!("[{i}].{name}"),
        expected: expected.into(),
        got,
    };
    if !r.score.is_finite() {
        return Err(field("score", "a finite number", r.score.to_string()));
    }
    let [_, _, w, h] = r.bbox;
    if !(r.bbox.iter().all(|v| v.is_finite()) && w >= 0.0 && h >= 0.0) {
        return Err(field(
            "bbox",
            "[x, y, w, h], finite, w and h ≥ 0",
            format!("{:?}", r.bbox),
        ));
    }
    if let Some(t) = r.time {
        if !t.is_finite() {
            return Err(field("time", "a finite number of seconds", t.to_string()));
        }
    }
    let rle_err = |field: &'static str| {
        move |source| DataError::Rle {
            path: path.to_path_buf(),
            entry: i,
            field,
            source,
        }
    };
    let rle = match r.segmentation {
        None => None,
        Some(s) => {
            let (height, width) =
                check_size(s.size[0], s.size[1]).map_err(rle_err("segmentation.size"))?;
            Some(
                match s.counts {
                    RawCounts::Compressed(c) => Rle::from_compressed(height, width, &c),
                    RawCounts::Runs(runs) => Rle::from_counts(height, width, runs),
                }
                .map_err(rle_err("segmentation.counts"))?,
            )
        }
    };
    Ok(Detection {
        entry: i,
        scene_id: r.scene_id,
        im_id: r.image_id,
        obj_id: r.category_id,
        score: r.score,
        bbox: r.bbox,
        rle,
        time: r.time,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn bbox_rectangles_cover_touched_pixels_and_clip() {
        let m = bbox_mask(&[1.5, 0.0, 1.0, 2.0], 4, 3);
        // u in ⌊1.5⌋..⌈2.5⌉ = 1..3, v in 0..2
        assert_eq!(m.count(), 4);
        assert!(m.get(1, 0) && m.get(2, 1) && !m.get(3, 0) && !m.get(1, 2));
        assert_eq!(bbox_mask(&[-5.0, -5.0, 1e300, 1e300], 4, 3).count(), 12);
        assert_eq!(bbox_mask(&[10.0, 0.0, 5.0, 5.0], 4, 3).count(), 0);
        assert_eq!(bbox_mask(&[1.0, 1.0, 0.0, 0.0], 4, 3).count(), 0);
    }

    #[test]
    fn list_length_is_bounded() {
        let one =
            r#"{"scene_id": 1, "image_id": 1, "category_id": 1, "score": 1, "bbox": [0, 0, 1, 1]}"#;
        let p = Path::new("det.json");
        let two = format!("[{one}, {one}]");
        assert_eq!(
            Detections::parse_with_limit(two.as_bytes(), p, 2)
                .unwrap()
                .entries(),
            2
        );
        let three = format!("[{one}, {one}, 0]");
        let e = Detections::parse_with_limit(three.as_bytes(), p, 2).unwrap_err();
        assert!(
            matches!(&e, DataError::Field { field, expected, .. }
                if field == "list length" && expected.contains("at most 2")),
            "{e:?}"
        );
    }
}
