//! YCB-Video list files: `train_data_list.txt`, `test_data_list.txt` (entries such as
//! `data/0048/000001` or `data_syn/000001`) and the toolbox's `keyframe.txt` (the 2 949 test
//! keyframes of videos 0048–0059, one `VVVV/FFFFFF` a line, e.g. `0048/000001`).
//!
//! Blank lines are skipped and each line is whitespace-trimmed. The number of entries is
//! bounded by [`crate::limits::MAX_LIST_LINES`].
//!
//! ```
//! use bipose_data::ycb::parse_keyframes;
//! let k = parse_keyframes("0048/000001\n\n0059/001925\n", "keyframe.txt".as_ref()).unwrap();
//! assert_eq!(k, vec![(48, 1), (59, 1925)]);
//! ```

use std::path::Path;

use crate::error::{read_text, DataError};
use crate::limits::MAX_LIST_LINES;

/// The non-blank, trimmed lines of `text` with their 1-based line numbers; an error when
/// there are more than [`MAX_LIST_LINES`].
fn entries<'a>(text: &'a str, path: &Path) -> Result<Vec<(usize, &'a str)>, DataError> {
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        if out.len() == MAX_LIST_LINES {
            return Err(DataError::Text {
                path: path.to_path_buf(),
                line: k + 1,
                detail: format!(
                    "more than {MAX_LIST_LINES} entries (bipose_data::limits::MAX_LIST_LINES)"
                ),
            });
        }
        out.push((k + 1, line));
    }
    Ok(out)
}

/// Reads a list file (`train_data_list.txt`, `test_data_list.txt`, `keyframe.txt`,
/// `classes.txt`): one entry per non-blank line, whitespace-trimmed.
pub fn read_list(path: &Path) -> Result<Vec<String>, DataError> {
    let text = read_text(path, "frame list")?;
    Ok(entries(&text, path)?
        .into_iter()
        .map(|(_, l)| l.to_string())
        .collect())
}

/// Reads `keyframe.txt`: `(video, frame)` for every line `VVVV/FFFFFF` (a leading `data/`,
/// as in `test_data_list.txt`, is accepted too).
///
/// # Errors
/// [`DataError::Missing`] / [`DataError::Io`]; [`DataError::Text`] with the 1-based line
/// number for a line that is not two `/`-separated decimal numbers fitting `u32`, or when
/// there are more than [`MAX_LIST_LINES`] lines.
pub fn read_keyframes(path: &Path) -> Result<Vec<(u32, u32)>, DataError> {
    let text = read_text(path, "keyframe list")?;
    parse_keyframes(&text, path)
}

/// [`read_keyframes`] on text already in memory; `path` names the file in errors.
pub fn parse_keyframes(text: &str, path: &Path) -> Result<Vec<(u32, u32)>, DataError> {
    entries(text, path)?
        .into_iter()
        .map(|(line, entry)| {
            parse_keyframe(entry).map_err(|detail| DataError::Text {
                path: path.to_path_buf(),
                line,
                detail: format!("`{entry}`: {detail}"),
            })
        })
        .collect()
}

/// One keyframe entry `VVVV/FFFFFF` (optionally `data/VVVV/FFFFFF`) → `(video, frame)`.
pub fn parse_keyframe(entry: &str) -> Result<(u32, u32), String> {
    let rest = entry.strip_prefix("data/").unwrap_or(entry);
    let Some((video, frame)) = rest.split_once('/') else {
        return Err("expected VIDEO/FRAME, e.g. 0048/000001".into());
    };
    let number = |s: &str, what: &str| -> Result<u32, String> {
        if s.is_empty() || !s.bytes().all(|b| b.is_ascii_digit()) {
            return Err(format!(
                "{what} `{s}` is not a decimal number (expected VIDEO/FRAME, e.g. 0048/000001)"
            ));
        }
        s.parse::<u32>()
            .map_err(|_| format!("{what} `{s}` does not fit in 32 bits"))
    };
    Ok((number(video, "video")?, number(frame, "frame")?))
}
