//! A tiny embedded bitmap font for labelling figures (no font crate).
//!
//! Each glyph is a `5 × 9` bit matrix: rows 0–6 hold capitals, digits and the x-height letters
//! (baseline after row 6), rows 7–8 the descenders of `g j p q y , _`. Row `r` is one byte whose
//! bits 4…0 are columns 0…4 (left to right). A string is laid out left to right with an advance
//! of 6 cells per character, every cell drawn as a `scale × scale` block, so a string of `n`
//! characters covers `(6n − 1)·scale × 9·scale` pixels. Characters outside the set are drawn as
//! `?`.
//!
//! ```
//! use bipose_model::font::{draw_text, text_width};
//! let mut img = image::RgbImage::new(40, 20);
//! let w = draw_text(&mut img, 1, 1, "A1", [255, 255, 255], 1);
//! assert_eq!(w, text_width("A1", 1));
//! assert_eq!(w, 11);
//! ```

use image::{Rgb, RgbImage};

/// Glyph width in cells.
pub const GLYPH_W: u32 = 5;
/// Glyph height in cells (7 above the baseline, 2 descender rows).
pub const GLYPH_H: u32 = 9;
/// Horizontal advance per character in cells (glyph + 1 blank column).
pub const ADVANCE: u32 = 6;

const fn g7(r: [u8; 7]) -> [u8; 9] {
    [r[0], r[1], r[2], r[3], r[4], r[5], r[6], 0, 0]
}

/// The bit rows of `c` (see the module docs); `?` for characters the font lacks.
pub fn glyph(c: char) -> [u8; 9] {
    match c {
        '0' => g7([0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E]),
        '1' => g7([0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E]),
        '2' => g7([0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F]),
        '3' => g7([0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E]),
        '4' => g7([0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02]),
        '5' => g7([0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E]),
        '6' => g7([0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E]),
        '7' => g7([0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08]),
        '8' => g7([0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E]),
        '9' => g7([0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C]),
        'A' => g7([0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11]),
        'B' => g7([0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E]),
        'C' => g7([0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E]),
        'D' => g7([0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C]),
        'E' => g7([0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F]),
        'F' => g7([0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10]),
        'G' => g7([0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F]),
        'H' => g7([0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11]),
        'I' => g7([0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E]),
        'J' => g7([0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C]),
        'K' => g7([0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11]),
        'L' => g7([0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F]),
        'M' => g7([0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11]),
        'N' => g7([0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11]),
        'O' => g7([0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E]),
        'P' => g7([0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10]),
        'Q' => g7([0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D]),
        'R' => g7([0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11]),
        'S' => g7([0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E]),
        'T' => g7([0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04]),
        'U' => g7([0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E]),
        'V' => g7([0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04]),
        'W' => g7([0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A]),
        'X' => g7([0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11]),
        'Y' => g7([0x11, 0x11, 0x0A, 0x04, 0x04, 0x04, 0x04]),
        'Z' => g7([0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F]),
        'a' => g7([0x00, 0x00, 0x0E, 0x01, 0x0F, 0x11, 0x0F]),
        'b' => g7([0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x1E]),
        'c' => g7([0x00, 0x00, 0x0E, 0x10, 0x10, 0x11, 0x0E]),
        'd' => g7([0x01, 0x01, 0x0D, 0x13, 0x11, 0x11, 0x0F]),
        'e' => g7([0x00, 0x00, 0x0E, 0x11, 0x1F, 0x10, 0x0E]),
        'f' => g7([0x06, 0x09, 0x08, 0x1C, 0x08, 0x08, 0x08]),
        'g' => [0x00, 0x00, 0x0F, 0x11, 0x11, 0x13, 0x0D, 0x01, 0x0E],
        'h' => g7([0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x11]),
        'i' => g7([0x04, 0x00, 0x0C, 0x04, 0x04, 0x04, 0x0E]),
        'j' => [0x02, 0x00, 0x06, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'k' => g7([0x10, 0x10, 0x12, 0x14, 0x18, 0x14, 0x12]),
        'l' => g7([0x0C, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E]),
        'm' => g7([0x00, 0x00, 0x1A, 0x15, 0x15, 0x15, 0x15]),
        'n' => g7([0x00, 0x00, 0x16, 0x19, 0x11, 0x11, 0x11]),
        'o' => g7([0x00, 0x00, 0x0E, 0x11, 0x11, 0x11, 0x0E]),
        'p' => [0x00, 0x00, 0x1E, 0x11, 0x11, 0x11, 0x1E, 0x10, 0x10],
        'q' => [0x00, 0x00, 0x0F, 0x11, 0x11, 0x11, 0x0F, 0x01, 0x01],
        'r' => g7([0x00, 0x00, 0x16, 0x19, 0x10, 0x10, 0x10]),
        's' => g7([0x00, 0x00, 0x0F, 0x10, 0x0E, 0x01, 0x1E]),
        't' => g7([0x08, 0x08, 0x1C, 0x08, 0x08, 0x09, 0x06]),
        'u' => g7([0x00, 0x00, 0x11, 0x11, 0x11, 0x13, 0x0D]),
        'v' => g7([0x00, 0x00, 0x11, 0x11, 0x11, 0x0A, 0x04]),
        'w' => g7([0x00, 0x00, 0x11, 0x11, 0x15, 0x15, 0x0A]),
        'x' => g7([0x00, 0x00, 0x11, 0x0A, 0x04, 0x0A, 0x11]),
        'y' => [0x00, 0x00, 0x11, 0x11, 0x11, 0x11, 0x0F, 0x01, 0x0E],
        'z' => g7([0x00, 0x00, 0x1F, 0x02, 0x04, 0x08, 0x1F]),
        ' ' => [0; 9],
        '.' => g7([0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C]),
        ',' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C, 0x04, 0x08],
        ':' => g7([0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00]),
        '%' => g7([0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03]),
        '(' => g7([0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02]),
        ')' => g7([0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08]),
        '-' => g7([0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00]),
        '+' => g7([0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00]),
        '/' => g7([0x01, 0x01, 0x02, 0x04, 0x08, 0x10, 0x10]),
        '<' => g7([0x02, 0x04, 0x08, 0x10, 0x08, 0x04, 0x02]),
        '>' => g7([0x08, 0x04, 0x02, 0x01, 0x02, 0x04, 0x08]),
        '=' => g7([0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00]),
        '_' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F, 0x00],
        '[' => g7([0x0E, 0x08, 0x08, 0x08, 0x08, 0x08, 0x0E]),
        ']' => g7([0x0E, 0x02, 0x02, 0x02, 0x02, 0x02, 0x0E]),
        '|' => g7([0x04, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04]),
        '°' => g7([0x0C, 0x12, 0x12, 0x0C, 0x00, 0x00, 0x00]),
        _ => g7([0x0E, 0x11, 0x01, 0x02, 0x04, 0x00, 0x04]),
    }
}

/// Width in pixels of `text` drawn at `scale`: `(6n − 1)·scale` for `n ≥ 1` characters, 0 for
/// an empty string.
pub fn text_width(text: &str, scale: u32) -> u32 {
    let n = text.chars().count() as u32;
    if n == 0 {
        0
    } else {
        (ADVANCE * n - 1) * scale
    }
}

/// Height in pixels of a line of text at `scale` (descenders included): `9·scale`.
pub fn text_height(scale: u32) -> u32 {
    GLYPH_H * scale
}

fn block(img: &mut RgbImage, x: i64, y: i64, s: i64, colour: [u8; 3]) {
    for yy in y..y + s {
        for xx in x..x + s {
            if xx >= 0 && yy >= 0 && (xx as u32) < img.width() && (yy as u32) < img.height() {
                img.put_pixel(xx as u32, yy as u32, Rgb(colour));
            }
        }
    }
}

/// Draws `text` with its top-left corner at `(x, y)` (pixels may fall outside the image: they are
/// clipped); returns the width drawn, [`text_width`]`(text, scale)`. `scale` 0 is treated as 1.
pub fn draw_text(
    img: &mut RgbImage,
    x: i64,
    y: i64,
    text: &str,
    colour: [u8; 3],
    scale: u32,
) -> u32 {
    let s = scale.max(1);
    for (k, c) in text.chars().enumerate() {
        let gx = x + (k as i64) * (ADVANCE * s) as i64;
        for (row, bits) in glyph(c).iter().enumerate() {
            for col in 0..GLYPH_W {
                if bits & (1 << (GLYPH_W - 1 - col)) != 0 {
                    block(
                        img,
                        gx + (col * s) as i64,
                        y + (row as u32 * s) as i64,
                        s as i64,
                        colour,
                    );
                }
            }
        }
    }
    text_width(text, s)
}

/// Draws `text` rotated 90° counter-clockwise (reading bottom to top), e.g. a y-axis label. The
/// rotated box is `9·scale` wide and [`text_width`] tall, with its left edge at `x` and its
/// bottom edge at `y_bottom` (the first character sits at the bottom).
pub fn draw_text_up(
    img: &mut RgbImage,
    x: i64,
    y_bottom: i64,
    text: &str,
    colour: [u8; 3],
    scale: u32,
) -> u32 {
    let s = scale.max(1) as i64;
    for (k, c) in text.chars().enumerate() {
        for (row, bits) in glyph(c).iter().enumerate() {
            for col in 0..GLYPH_W {
                if bits & (1 << (GLYPH_W - 1 - col)) != 0 {
                    // Unrotated cell (tx, ty) → rotated (x + ty, y_bottom − 1 − tx).
                    let tx = (k as i64) * ADVANCE as i64 * s + col as i64 * s;
                    let ty = row as i64 * s;
                    block(img, x + ty, y_bottom - tx - s, s, colour);
                }
            }
        }
    }
    text_width(text, s as u32)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ink_box(img: &RgbImage, bg: [u8; 3]) -> Option<(u32, u32, u32, u32)> {
        let mut b: Option<(u32, u32, u32, u32)> = None;
        for (x, y, p) in img.enumerate_pixels() {
            if p.0 != bg {
                b = Some(match b {
                    None => (x, y, x, y),
                    Some((x0, y0, x1, y1)) => (x0.min(x), y0.min(y), x1.max(x), y1.max(y)),
                });
            }
        }
        b
    }

    #[test]
    fn text_ink_stays_inside_its_box() {
        for scale in [1u32, 2, 3] {
            let mut img = RgbImage::new(300, 60);
            let (x, y) = (7i64, 5i64);
            let text = "Ag(-S) 100%";
            let w = draw_text(&mut img, x, y, text, [255, 255, 0], scale);
            assert_eq!(w, text_width(text, scale));
            let (x0, y0, x1, y1) = ink_box(&img, [0, 0, 0]).expect("some ink");
            // Ink inside [x, x + w) × [y, y + 9·scale).
            assert!(x0 as i64 >= x && y0 as i64 >= y, "scale {scale}: {x0},{y0}");
            assert!((x1 as i64) < x + w as i64, "scale {scale}: right {x1}");
            assert!(
                (y1 as i64) < y + text_height(scale) as i64,
                "scale {scale}: bottom {y1}"
            );
            // 'A' starts in column 0 at row 1 and '%' ends in the last column; 'g' has a descender.
            assert_eq!(x0 as i64, x);
            assert_eq!(x1 as i64, x + w as i64 - 1);
            assert_eq!(y0 as i64, y);
            assert!(y1 as i64 >= y + 7 * scale as i64);
        }
    }

    #[test]
    fn every_listed_character_has_its_own_glyph_and_unknown_is_a_question_mark() {
        let set = "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz.,:%()-+/<>=_[]|°";
        let q = glyph('?');
        let mut seen = std::collections::HashSet::new();
        for c in set.chars() {
            let g = glyph(c);
            assert_ne!(g, [0; 9], "{c} is blank");
            assert_ne!(g, q, "{c} falls back to ?");
            assert!(g.iter().all(|r| *r < 32), "{c} wider than 5");
            assert!(seen.insert(g), "{c} duplicates another glyph");
        }
        assert_eq!(glyph('~'), q);
        assert_eq!(glyph(' '), [0; 9]);
        assert_eq!(text_width("", 2), 0);
    }

    #[test]
    fn rotated_text_fills_a_tall_box() {
        let mut img = RgbImage::new(40, 120);
        let h = draw_text_up(&mut img, 10, 100, "acc (%)", [9, 9, 9], 1);
        let (x0, y0, x1, y1) = ink_box(&img, [0, 0, 0]).expect("ink");
        assert!(x0 >= 10 && x1 < 10 + 9, "{x0}..{x1}");
        assert!(y1 < 100 && y0 as i64 >= 100 - h as i64, "{y0}..{y1}");
        assert!(y1 - y0 > x1 - x0, "taller than wide");
    }
}
