//! PLY reader and writer (Stanford polygon format), ASCII and binary of both
//! endiannesses.
//!
//! A PLY file is a text header that declares elements (`element vertex N`)
//! and their properties (`property float x`, `property list uchar int
//! vertex_indices`), followed by the element records in declaration order.
//! Vertex properties are read **by name**, whatever their order or scalar
//! type: `x y z`, `nx ny nz`, `red green blue` (`alpha` is ignored) and
//! texture coordinates (`texture_u texture_v`, `s t` or `u v`). Integer colours
//! are divided by the type's maximum (255 for `uchar`), float colours are taken
//! as 0..1. Faces with n > 3 vertices are split into the fan
//! `(0, k, k+1)`, k = 1..n−2. Unknown elements and properties are parsed and skipped.
//!
//! Robustness: the declared record counts are never trusted for allocation;
//! reservations are capped by the bytes left in the file divided by the
//! smallest possible record, so a header claiming 10¹² vertices fails
//! with an error instead of allocating.
//!
//! ```
//! # use bipose_data::mesh::ply::parse_ply;
//! let text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
//!             property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\
//!             0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
//! let ply = parse_ply(text.as_bytes(), std::path::Path::new("tri.ply")).unwrap();
//! assert_eq!(ply.positions.len(), 3);
//! assert_eq!(ply.faces, vec![[0, 1, 2]]);
//! ```

use std::path::Path;

use nalgebra::Vector3;

use crate::error::{read_bytes, write_atomic, DataError};
use crate::mesh::Mesh;

/// The body encoding of a PLY file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyFormat {
    /// `format ascii 1.0`.
    Ascii,
    /// `format binary_little_endian 1.0`.
    BinaryLittleEndian,
    /// `format binary_big_endian 1.0`.
    BinaryBigEndian,
}

impl PlyFormat {
    fn header_name(self) -> &'static str {
        match self {
            PlyFormat::Ascii => "ascii",
            PlyFormat::BinaryLittleEndian => "binary_little_endian",
            PlyFormat::BinaryBigEndian => "binary_big_endian",
        }
    }
}

/// Everything a PLY file holds that bipose uses, in the file's own units.
#[derive(Debug, Clone, PartialEq)]
pub struct PlyData {
    /// The body encoding.
    pub format: PlyFormat,
    /// Vertex positions (file units, e.g. mm for BOP models).
    pub positions: Vec<Vector3<f64>>,
    /// Vertex normals exactly as stored (not renormalised); empty when absent.
    pub normals: Vec<Vector3<f64>>,
    /// Vertex colours scaled to 0..1; empty when absent.
    pub colors: Vec<Vector3<f64>>,
    /// Per-vertex texture coordinates (u, v); empty when absent.
    pub texcoords: Vec<[f64; 2]>,
    /// Triangles (polygons split into fans).
    pub faces: Vec<[u32; 3]>,
    /// The `comment TextureFile <name>` entry, if any.
    pub texture_file: Option<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }

    /// Divisor that maps a colour of this type to 0..1.
    fn color_divisor(self) -> f64 {
        match self {
            Scalar::U16 => 65535.0,
            Scalar::F32 | Scalar::F64 => 1.0,
            _ => 255.0,
        }
    }
}

#[derive(Debug, Clone, Copy)]
enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug, Clone)]
struct Property {
    name: String,
    kind: Kind,
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: u64,
    props: Vec<Property>,
}

impl Element {
    /// Smallest number of body bytes one record can occupy.
    fn min_record_bytes(&self, format: PlyFormat) -> usize {
        let per = self.props.iter().map(|p| match (format, p.kind) {
            (PlyFormat::Ascii, _) => 2,
            (_, Kind::Scalar(s)) => s.size(),
            (_, Kind::List { count, .. }) => count.size(),
        });
        per.sum::<usize>().max(1)
    }
}

struct Header {
    format: PlyFormat,
    elements: Vec<Element>,
    texture_file: Option<String>,
    body_start: usize,
    body_first_line: usize,
}

fn header_err(path: &Path, line: usize, detail: impl Into<String>) -> DataError {
    DataError::Ply {
        path: path.to_path_buf(),
        element: "header".into(),
        location: "line",
        line,
        detail: detail.into(),
    }
}

fn parse_header(bytes: &[u8], path: &Path) -> Result<Header, DataError> {
    let mut pos = 0usize;
    let mut line_no = 0usize;
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut texture_file = None;
    loop {
        if pos >= bytes.len() {
            return Err(header_err(path, line_no, "end of file before `end_header`"));
        }
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |k| pos + k);
        line_no += 1;
        let raw = &bytes[pos..end];
        pos = (end + 1).min(bytes.len());
        let line = std::str::from_utf8(raw)
            .map_err(|_| header_err(path, line_no, "header line is not UTF-8 text"))?
            .trim_end_matches('\r');
        let words: Vec<&str> = line.split_whitespace().collect();
        if line_no == 1 {
            if words != ["ply"] {
                return Err(header_err(
                    path,
                    1,
                    format!("expected magic `ply`, got `{line}`"),
                ));
            }
            continue;
        }
        match words.first().copied() {
            None => continue,
            Some("format") => {
                let f = match words.get(1).copied() {
                    Some("ascii") => PlyFormat::Ascii,
                    Some("binary_little_endian") => PlyFormat::BinaryLittleEndian,
                    Some("binary_big_endian") => PlyFormat::BinaryBigEndian,
                    other => {
                        return Err(header_err(
                            path,
                            line_no,
                            format!("expected format ascii|binary_little_endian|binary_big_endian, got {other:?}"),
                        ))
                    }
                };
                format = Some(f);
            }
            Some("comment") => {
                if words
                    .get(1)
                    .is_some_and(|w| w.eq_ignore_ascii_case("TextureFile"))
                {
                    texture_file = words.get(2).map(|s| s.to_string());
                }
            }
            Some("obj_info") => {}
            Some("element") => {
                if words.len() != 3 {
                    return Err(header_err(
                        path,
                        line_no,
                        format!("expected `element NAME COUNT`, got `{line}`"),
                    ));
                }
                let count: u64 = words[2].parse().map_err(|_| {
                    header_err(
                        path,
                        line_no,
                        format!("element count `{}` is not a non-negative integer", words[2]),
                    )
                })?;
                // A second `vertex` or `face` element would append records
                // whose attribute sets differ from the first, breaking the
                // "parallel to positions" invariant of `PlyData`.
                if matches!(words[1], "vertex" | "face")
                    && elements.iter().any(|e| e.name == words[1])
                {
                    return Err(header_err(
                        path,
                        line_no,
                        format!("a second `{}` element is not supported", words[1]),
                    ));
                }
                let limit = match words[1] {
                    "vertex" => Some(crate::limits::MAX_MESH_VERTICES),
                    "face" => Some(crate::limits::MAX_MESH_FACES),
                    _ => None,
                };
                if let Some(limit) = limit.filter(|&l| count > l) {
                    return Err(header_err(
                        path,
                        line_no,
                        format!(
                            "element {} count {count} is above the limit {limit} (bipose_data::limits)",
                            words[1]
                        ),
                    ));
                }
                elements.push(Element {
                    name: words[1].to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            Some("property") => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| header_err(path, line_no, "property before any element"))?;
                let kind = if words.get(1) == Some(&"list") {
                    if words.len() != 5 {
                        return Err(header_err(
                            path,
                            line_no,
                            format!(
                                "expected `property list COUNT_TYPE ITEM_TYPE NAME`, got `{line}`"
                            ),
                        ));
                    }
                    let count = Scalar::parse(words[2]).ok_or_else(|| {
                        header_err(
                            path,
                            line_no,
                            format!("unknown property type `{}`", words[2]),
                        )
                    })?;
                    if !count.is_integer() {
                        return Err(header_err(
                            path,
                            line_no,
                            format!("list count type `{}` is not an integer type", words[2]),
                        ));
                    }
                    let item = Scalar::parse(words[3]).ok_or_else(|| {
                        header_err(
                            path,
                            line_no,
                            format!("unknown property type `{}`", words[3]),
                        )
                    })?;
                    Kind::List { count, item }
                } else {
                    if words.len() != 3 {
                        return Err(header_err(
                            path,
                            line_no,
                            format!("expected `property TYPE NAME`, got `{line}`"),
                        ));
                    }
                    let s = Scalar::parse(words[1]).ok_or_else(|| {
                        header_err(
                            path,
                            line_no,
                            format!("unknown property type `{}`", words[1]),
                        )
                    })?;
                    Kind::Scalar(s)
                };
                let name = words[words.len() - 1].to_string();
                el.props.push(Property { name, kind });
            }
            Some("end_header") => break,
            Some(other) => {
                return Err(header_err(
                    path,
                    line_no,
                    format!("unknown header keyword `{other}`"),
                ));
            }
        }
    }
    let format = format.ok_or_else(|| header_err(path, line_no, "no `format` line"))?;
    Ok(Header {
        format,
        elements,
        texture_file,
        body_start: pos,
        body_first_line: line_no + 1,
    })
}

/// A cursor over the body that yields scalars in either encoding.
struct Body<'a> {
    bytes: &'a [u8],
    pos: usize,
    format: PlyFormat,
    /// 1-based text line of `pos` (ASCII bodies).
    line: usize,
}

impl<'a> Body<'a> {
    fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    fn next_token(&mut self) -> Option<&'a str> {
        let b = self.bytes;
        while self.pos < b.len() && b[self.pos].is_ascii_whitespace() {
            if b[self.pos] == b'\n' {
                self.line += 1;
            }
            self.pos += 1;
        }
        if self.pos >= b.len() {
            return None;
        }
        let start = self.pos;
        while self.pos < b.len() && !b[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        std::str::from_utf8(&b[start..self.pos]).ok()
    }

    fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        let s = self.bytes.get(self.pos..self.pos + N)?;
        self.pos += N;
        let mut out = [0u8; N];
        out.copy_from_slice(s);
        Some(out)
    }

    /// Reads one scalar of type `ty` as f64 (exact for every integer type).
    fn read(&mut self, ty: Scalar) -> Result<f64, String> {
        if self.format == PlyFormat::Ascii {
            let tok = self
                .next_token()
                .ok_or_else(|| "unexpected end of file".to_string())?;
            return if ty.is_integer() {
                let v: i64 = tok
                    .parse()
                    .map_err(|_| format!("expected an integer, got `{tok}`"))?;
                let (lo, hi) = match ty {
                    Scalar::I8 => (i8::MIN as i64, i8::MAX as i64),
                    Scalar::U8 => (0, u8::MAX as i64),
                    Scalar::I16 => (i16::MIN as i64, i16::MAX as i64),
                    Scalar::U16 => (0, u16::MAX as i64),
                    Scalar::I32 => (i32::MIN as i64, i32::MAX as i64),
                    _ => (0, u32::MAX as i64),
                };
                if v < lo || v > hi {
                    return Err(format!("value {v} out of range of {ty:?}"));
                }
                Ok(v as f64)
            } else {
                tok.parse::<f64>()
                    .map_err(|_| format!("expected a number, got `{tok}`"))
            };
        }
        let le = self.format == PlyFormat::BinaryLittleEndian;
        let eof = || "unexpected end of file".to_string();
        macro_rules! num {
            ($t:ty, $n:literal) => {{
                let b = self.take::<$n>().ok_or_else(eof)?;
                (if le {
                    <$t>::from_le_bytes(b)
                } else {
                    <$t>::from_be_bytes(b)
                }) as f64
            }};
        }
        Ok(match ty {
            Scalar::I8 => num!(i8, 1),
            Scalar::U8 => num!(u8, 1),
            Scalar::I16 => num!(i16, 2),
            Scalar::U16 => num!(u16, 2),
            Scalar::I32 => num!(i32, 4),
            Scalar::U32 => num!(u32, 4),
            Scalar::F32 => num!(f32, 4),
            Scalar::F64 => num!(f64, 8),
        })
    }
}

/// Which vertex slot a property fills.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Slot {
    Pos(usize),
    Normal(usize),
    Color(usize),
    Tex(usize),
    Skip,
}

fn vertex_slot(name: &str) -> Slot {
    match name {
        "x" => Slot::Pos(0),
        "y" => Slot::Pos(1),
        "z" => Slot::Pos(2),
        "nx" | "normal_x" => Slot::Normal(0),
        "ny" | "normal_y" => Slot::Normal(1),
        "nz" | "normal_z" => Slot::Normal(2),
        "red" | "r" | "diffuse_red" => Slot::Color(0),
        "green" | "g" | "diffuse_green" => Slot::Color(1),
        "blue" | "b" | "diffuse_blue" => Slot::Color(2),
        "texture_u" | "s" | "u" | "texcoord_u" => Slot::Tex(0),
        "texture_v" | "t" | "v" | "texcoord_v" => Slot::Tex(1),
        _ => Slot::Skip,
    }
}

/// Reads a PLY file from disk (see [`parse_ply`]).
pub fn read_ply(path: &Path) -> Result<PlyData, DataError> {
    let bytes = read_bytes(path, "PLY mesh")?;
    parse_ply(&bytes, path)
}

/// Parses the bytes of a PLY file; `path` only labels errors.
///
/// Requires a `vertex` element with `x y z`; a `face` element is optional
/// (a point cloud). Every face index must address an existing vertex.
pub fn parse_ply(bytes: &[u8], path: &Path) -> Result<PlyData, DataError> {
    let header = parse_header(bytes, path)?;
    let format = header.format;
    let mut body = Body {
        bytes,
        pos: header.body_start,
        format,
        line: header.body_first_line,
    };
    let mut out = PlyData {
        format,
        positions: Vec::new(),
        normals: Vec::new(),
        colors: Vec::new(),
        texcoords: Vec::new(),
        faces: Vec::new(),
        texture_file: header.texture_file.clone(),
    };
    let mut saw_vertex = false;
    for el in &header.elements {
        let ctx = ElementCtx { path, el, format };
        let min_bytes = el.min_record_bytes(format) as u64;
        let remaining = body.remaining() as u64;
        if el.count.saturating_mul(min_bytes) > remaining {
            return Err(ctx.err(
                &body,
                0,
                format!(
                    "header declares {} records (at least {} bytes) but only {} bytes remain",
                    el.count,
                    el.count.saturating_mul(min_bytes),
                    remaining
                ),
            ));
        }
        match el.name.as_str() {
            "vertex" => {
                saw_vertex = true;
                read_vertices(&ctx, &mut body, &mut out)?;
            }
            "face" => {
                if !saw_vertex {
                    return Err(ctx.err(&body, 0, "face element before the vertex element".into()));
                }
                read_faces(&ctx, &mut body, &mut out)?;
            }
            _ => skip_element(&ctx, &mut body)?,
        }
    }
    if !saw_vertex {
        return Err(header_err(
            path,
            header.body_first_line - 1,
            "no `vertex` element",
        ));
    }
    check_no_trailing_data(bytes, &mut body, path)?;
    Ok(out)
}

/// The element being read, for its error messages.
struct ElementCtx<'a> {
    path: &'a Path,
    el: &'a Element,
    format: PlyFormat,
}

impl ElementCtx<'_> {
    /// An error in record `rec` (binary) or at the body's current line (ASCII).
    fn err(&self, body: &Body, rec: u64, detail: String) -> DataError {
        let ascii = self.format == PlyFormat::Ascii;
        DataError::Ply {
            path: self.path.to_path_buf(),
            element: self.el.name.clone(),
            location: if ascii { "line" } else { "record" },
            line: if ascii { body.line } else { rec as usize },
            detail,
        }
    }
}

/// Reads the `vertex` element: positions (required), normals, colours and texture coordinates
/// when all their components are present; every value must be finite.
fn read_vertices(ctx: &ElementCtx, body: &mut Body, out: &mut PlyData) -> Result<(), DataError> {
    let el = ctx.el;
    // The count fits in the file (checked by the caller), hence in usize.
    let n = el.count as usize;
    let slots: Vec<Slot> = el.props.iter().map(|p| vertex_slot(&p.name)).collect();
    for want in 0..3 {
        if !slots.contains(&Slot::Pos(want)) {
            return Err(ctx.err(body, 0, format!("no property `{}`", ["x", "y", "z"][want])));
        }
    }
    let has_n = (0..3).all(|k| slots.contains(&Slot::Normal(k)));
    let has_c = (0..3).all(|k| slots.contains(&Slot::Color(k)));
    let has_t = (0..2).all(|k| slots.contains(&Slot::Tex(k)));
    let mut color_div = [1.0f64; 3];
    for (p, s) in el.props.iter().zip(&slots) {
        match (s, p.kind) {
            (Slot::Color(k), Kind::Scalar(t)) => color_div[*k] = t.color_divisor(),
            (Slot::Skip, _) => {}
            (_, Kind::List { .. }) => {
                return Err(ctx.err(
                    body,
                    0,
                    format!("property `{}` must be a scalar, not a list", p.name),
                ))
            }
            _ => {}
        }
    }
    out.positions.reserve(n);
    if has_n {
        out.normals.reserve(n);
    }
    if has_c {
        out.colors.reserve(n);
    }
    if has_t {
        out.texcoords.reserve(n);
    }
    for rec in 0..el.count {
        let (mut p, mut nn, mut c, mut t) = ([0.0; 3], [0.0; 3], [0.0; 3], [0.0; 2]);
        for (prop, slot) in el.props.iter().zip(&slots) {
            match prop.kind {
                Kind::Scalar(ty) => {
                    let v = body.read(ty).map_err(|d| ctx.err(body, rec, d))?;
                    match *slot {
                        Slot::Pos(k) => p[k] = v,
                        Slot::Normal(k) => nn[k] = v,
                        Slot::Color(k) => c[k] = v / color_div[k],
                        Slot::Tex(k) => t[k] = v,
                        Slot::Skip => {}
                    }
                }
                Kind::List { count, item } => {
                    skip_list(body, count, item).map_err(|d| ctx.err(body, rec, d))?
                }
            }
        }
        if !p.iter().all(|v| v.is_finite()) {
            return Err(ctx.err(body, rec, format!("non-finite position {p:?}")));
        }
        if has_n && !nn.iter().all(|v| v.is_finite()) {
            return Err(ctx.err(body, rec, format!("non-finite normal {nn:?}")));
        }
        if has_c && !c.iter().all(|v| v.is_finite()) {
            return Err(ctx.err(body, rec, format!("non-finite colour {c:?}")));
        }
        if has_t && !t.iter().all(|v| v.is_finite()) {
            return Err(ctx.err(body, rec, format!("non-finite texture coordinate {t:?}")));
        }
        out.positions.push(Vector3::from(p));
        if has_n {
            out.normals.push(Vector3::from(nn));
        }
        if has_c {
            out.colors.push(Vector3::from(c));
        }
        if has_t {
            out.texcoords.push(t);
        }
    }
    Ok(())
}

/// Reads the `face` element (after the vertices): polygons of ≥ 3 existing vertex indices,
/// fanned into triangles.
fn read_faces(ctx: &ElementCtx, body: &mut Body, out: &mut PlyData) -> Result<(), DataError> {
    let el = ctx.el;
    let idx_prop = el
        .props
        .iter()
        .position(|p| p.name == "vertex_indices" || p.name == "vertex_index")
        .ok_or_else(|| ctx.err(body, 0, "no list property `vertex_indices`".into()))?;
    if !matches!(el.props[idx_prop].kind, Kind::List { .. }) {
        return Err(ctx.err(body, 0, "`vertex_indices` must be a list".into()));
    }
    let nv = out.positions.len() as u64;
    // The count fits in the file (checked by the caller), hence in usize.
    out.faces.reserve(el.count as usize);
    let mut poly: Vec<u32> = Vec::with_capacity(8);
    for rec in 0..el.count {
        for (pi, prop) in el.props.iter().enumerate() {
            match prop.kind {
                Kind::Scalar(ty) => {
                    body.read(ty).map_err(|d| ctx.err(body, rec, d))?;
                }
                Kind::List { count, item } if pi == idx_prop => {
                    let k = body.read(count).map_err(|d| ctx.err(body, rec, d))?;
                    if !(3.0..=1.0e6).contains(&k) {
                        return Err(ctx.err(
                            body,
                            rec,
                            format!("face with {k} vertices (need ≥ 3)"),
                        ));
                    }
                    poly.clear();
                    for _ in 0..k as usize {
                        let v = body.read(item).map_err(|d| ctx.err(body, rec, d))?;
                        if v < 0.0 || v >= nv as f64 || v.fract() != 0.0 {
                            return Err(ctx.err(
                                body,
                                rec,
                                format!("vertex index {v} outside 0..{nv}"),
                            ));
                        }
                        poly.push(v as u32);
                    }
                    for j in 1..poly.len() - 1 {
                        out.faces.push([poly[0], poly[j], poly[j + 1]]);
                    }
                }
                Kind::List { count, item } => {
                    skip_list(body, count, item).map_err(|d| ctx.err(body, rec, d))?
                }
            }
        }
    }
    Ok(())
}

/// Reads past every record of an element bipose does not use.
fn skip_element(ctx: &ElementCtx, body: &mut Body) -> Result<(), DataError> {
    for rec in 0..ctx.el.count {
        for prop in &ctx.el.props {
            match prop.kind {
                Kind::Scalar(ty) => {
                    body.read(ty).map_err(|d| ctx.err(body, rec, d))?;
                }
                Kind::List { count, item } => {
                    skip_list(body, count, item).map_err(|d| ctx.err(body, rec, d))?
                }
            }
        }
    }
    Ok(())
}

/// Anything left after the last declared element means the header under-declared its counts.
fn check_no_trailing_data(bytes: &[u8], body: &mut Body, path: &Path) -> Result<(), DataError> {
    match body.format {
        PlyFormat::Ascii => {
            let line = body.line;
            if let Some(tok) = body.next_token() {
                return Err(DataError::Ply {
                    path: path.to_path_buf(),
                    element: "body".into(),
                    location: "line",
                    line: body.line.max(line),
                    detail: format!("unexpected data `{tok}` after the last declared element"),
                });
            }
        }
        _ => {
            let rest = &bytes[body.pos..];
            if !rest.iter().all(|b| b.is_ascii_whitespace()) {
                return Err(DataError::Ply {
                    path: path.to_path_buf(),
                    element: "body".into(),
                    location: "record",
                    line: 0,
                    detail: format!(
                        "{} unexpected bytes after the last declared element",
                        rest.len()
                    ),
                });
            }
        }
    }
    Ok(())
}

fn skip_list(body: &mut Body, count: Scalar, item: Scalar) -> Result<(), String> {
    let k = body.read(count)?;
    if k < 0.0 || k > body.remaining() as f64 {
        return Err(format!("list length {k} exceeds the remaining file"));
    }
    for _ in 0..k as usize {
        body.read(item)?;
    }
    Ok(())
}

/// Writes `mesh` as PLY: `float x y z` (times `scale_from_metres`, e.g. 1000
/// for mm), `float nx ny nz` when the mesh has normals, `uchar red green blue`
/// when it has colours, and `list uchar int vertex_indices` faces. Atomic.
pub fn write_ply_format(
    path: &Path,
    mesh: &Mesh,
    scale_from_metres: f64,
    format: PlyFormat,
) -> Result<(), DataError> {
    let n = mesh.positions.len();
    if !mesh.normals.is_empty() && mesh.normals.len() != n {
        return Err(DataError::invalid(
            "mesh",
            format!(
                "{} normals for {} vertices (writing {})",
                mesh.normals.len(),
                n,
                path.display()
            ),
        ));
    }
    if !mesh.colors.is_empty() && mesh.colors.len() != n {
        return Err(DataError::invalid(
            "mesh",
            format!(
                "{} colours for {} vertices (writing {})",
                mesh.colors.len(),
                n,
                path.display()
            ),
        ));
    }
    if let Some(f) = mesh
        .faces
        .iter()
        .find(|f| f.iter().any(|&i| i as usize >= n))
    {
        return Err(DataError::invalid(
            "mesh",
            format!("face {f:?} indexes past {n} vertices"),
        ));
    }
    let has_n = !mesh.normals.is_empty();
    let has_c = !mesh.colors.is_empty();
    let mut head = String::new();
    head.push_str("ply\n");
    head.push_str(&format!("format {} 1.0\n", format.header_name()));
    head.push_str("comment written by bipose-data\n");
    head.push_str(&format!(
        "element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
    ));
    if has_n {
        head.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    if has_c {
        head.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    head.push_str(&format!(
        "element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.faces.len()
    ));
    let mut buf = head.into_bytes();
    let to_u8 = |c: f64| (c.clamp(0.0, 1.0) * 255.0).round() as u8;
    match format {
        PlyFormat::Ascii => {
            use std::fmt::Write;
            let mut s = String::with_capacity(n * 48);
            for i in 0..n {
                let p = mesh.positions[i] * scale_from_metres;
                let _ = write!(s, "{} {} {}", p.x as f32, p.y as f32, p.z as f32);
                if has_n {
                    let q = mesh.normals[i];
                    let _ = write!(s, " {} {} {}", q.x as f32, q.y as f32, q.z as f32);
                }
                if has_c {
                    let c = mesh.colors[i];
                    let _ = write!(s, " {} {} {}", to_u8(c.x), to_u8(c.y), to_u8(c.z));
                }
                s.push('\n');
            }
            for f in &mesh.faces {
                let _ = writeln!(s, "3 {} {} {}", f[0], f[1], f[2]);
            }
            buf.extend_from_slice(s.as_bytes());
        }
        _ => {
            let le = format == PlyFormat::BinaryLittleEndian;
            let f32b = |v: f64| {
                if le {
                    (v as f32).to_le_bytes()
                } else {
                    (v as f32).to_be_bytes()
                }
            };
            for i in 0..n {
                let p = mesh.positions[i] * scale_from_metres;
                for v in [p.x, p.y, p.z] {
                    buf.extend_from_slice(&f32b(v));
                }
                if has_n {
                    let q = mesh.normals[i];
                    for v in [q.x, q.y, q.z] {
                        buf.extend_from_slice(&f32b(v));
                    }
                }
                if has_c {
                    let c = mesh.colors[i];
                    buf.extend_from_slice(&[to_u8(c.x), to_u8(c.y), to_u8(c.z)]);
                }
            }
            for f in &mesh.faces {
                buf.push(3);
                for &i in f {
                    let i = i as i32;
                    buf.extend_from_slice(&if le { i.to_le_bytes() } else { i.to_be_bytes() });
                }
            }
        }
    }
    write_atomic(path, &buf)
}
