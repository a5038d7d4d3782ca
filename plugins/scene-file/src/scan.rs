//! Reading a recorded point cloud (PLY or XYZ) and filtering it: the pure part of `scene-file`.
//!
//! Every error names the file. XYZ errors are located as `path:line:column` (1-based; the column
//! counts characters and points at the offending field). PLY errors name the vertex, 0-based as
//! PLY face lists count them, plus the line for ascii files.
//!
//! The PLY reader is this module's own, not `seebelow_geometry::io`'s: it streams the vertices
//! (24 bytes a point, where the geometry reader keeps a map of every property per vertex), it
//! refuses a vertex count above `max_points` from the header before reading anything, and its
//! errors name the vertex rather than the parser's line.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

use seebelow_sdk::Vec3;
use seebelow_sdk::fs::{MAX_DATA_BYTES, ReadError, open_bounded};

use crate::{Format, Frame, SceneFileConfig};

/// Default of `max_points`.
pub const DEFAULT_MAX_POINTS: usize = 5_000_000;

/// Longest PLY header read (bytes).
const MAX_HEADER_BYTES: u64 = 1 << 20;

/// Largest |coordinate / voxel_m| voxel keys hold exactly (well inside `i64`).
const MAX_VOXEL_INDEX: f64 = 9.0e15;

/// Why a scan could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ScanError {
    /// A config value is out of range.
    #[error("{key}: {message}")]
    Config {
        /// The config key.
        key: &'static str,
        /// What it must satisfy.
        message: String,
    },
    /// The file could not be opened (missing, not a regular file, larger than 1 GiB).
    #[error(transparent)]
    Open(#[from] ReadError),
    /// Reading failed part-way.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A malformed, truncated or non-finite PLY file.
    #[error("{}: malformed PLY file: {reason}", path.display())]
    Ply {
        /// The file.
        path: PathBuf,
        /// What is wrong, and where (header line or vertex).
        reason: String,
    },
    /// A malformed XYZ line.
    #[error("{}:{line}{}: {reason}", path.display(), column.map_or(String::new(), |c| format!(":{c}")))]
    Xyz {
        /// The file.
        path: PathBuf,
        /// The line (1-based).
        line: usize,
        /// The column (1-based, characters), when one field is to blame.
        column: Option<usize>,
        /// What is wrong.
        reason: String,
    },
    /// The file holds no points.
    #[error("{}: no points ({why})", path.display())]
    NoPoints {
        /// The file.
        path: PathBuf,
        /// Why: empty file, zero vertices, only comments.
        why: &'static str,
    },
    /// The file holds more points than `max_points`.
    #[error("{}: {}", path.display(), too_many(declared, limit))]
    TooManyPoints {
        /// The file.
        path: PathBuf,
        /// `max_points`.
        limit: usize,
        /// The PLY header's vertex count (XYZ files stop at the first point too many).
        declared: Option<usize>,
    },
    /// The depth range removed every point.
    #[error("{}: no points left after depth_range_m = [{}, {}] ({read} points read)", path.display(), range[0], range[1])]
    AllFiltered {
        /// The file.
        path: PathBuf,
        /// `depth_range_m` (m).
        range: [f64; 2],
        /// Points in the file.
        read: usize,
    },
    /// A point too far from the origin for integer voxel keys.
    #[error("point ({}, {}, {}) is too far from the origin for voxel_m = {edge}", point.x, point.y, point.z)]
    VoxelOverflow {
        /// The point (m).
        point: Vec3,
        /// `voxel_m` (m).
        edge: f64,
    },
}

impl ScanError {
    /// The config key this error is about: `path` for everything about the file itself.
    pub fn config_key(&self) -> &'static str {
        match self {
            ScanError::Config { key, .. } => key,
            ScanError::TooManyPoints { .. } => "max_points",
            ScanError::AllFiltered { .. } => "depth_range_m",
            ScanError::VoxelOverflow { .. } => "voxel_m",
            _ => "path",
        }
    }
}

/// The message of [`ScanError::TooManyPoints`].
fn too_many(declared: &Option<usize>, limit: &usize) -> String {
    match declared {
        Some(n) => format!("the header declares {n} vertices, more than max_points = {limit}"),
        None => format!("more than max_points = {limit} points"),
    }
}

fn config(key: &'static str, message: impl Into<String>) -> ScanError {
    ScanError::Config {
        key,
        message: message.into(),
    }
}

/// `path` as read: relative paths are resolved against the working directory.
pub fn resolve_path(path: &str) -> PathBuf {
    let p = Path::new(path);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir().map_or_else(|_| p.to_path_buf(), |d| d.join(p))
    }
}

/// The format to read `cfg.path` as: `ply` or `xyz` (never `auto`).
pub fn file_format(cfg: &SceneFileConfig) -> Result<Format, ScanError> {
    if cfg.format != Format::Auto {
        return Ok(cfg.format);
    }
    let ext = Path::new(&cfg.path)
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext.as_deref() {
        Some("ply") => Ok(Format::Ply),
        Some("xyz" | "txt" | "pts") => Ok(Format::Xyz),
        _ => Err(config(
            "format",
            format!(
                "cannot tell the format of `{}` from its extension (.ply is PLY; .xyz, .txt, \
                 .pts are XYZ): set format = \"ply\" or \"xyz\"",
                cfg.path
            ),
        )),
    }
}

/// Checks the config's values (not the file).
pub fn validate(cfg: &SceneFileConfig) -> Result<(), ScanError> {
    if cfg.path.trim().is_empty() {
        return Err(config(
            "path",
            "is empty: name the recorded point cloud (a .ply, .xyz, .txt or .pts file)",
        ));
    }
    file_format(cfg)?;
    if let Some([lo, hi]) = cfg.depth_range_m {
        if cfg.frame == Frame::Base {
            return Err(config(
                "depth_range_m",
                "depth is the camera's z, but frame = \"base\": remove depth_range_m, or give a \
                 camera-frame file",
            ));
        }
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(config(
                "depth_range_m",
                format!("must be [min, max] with finite min < max (m), got [{lo}, {hi}]"),
            ));
        }
    }
    if !(cfg.voxel_m.is_finite() && cfg.voxel_m >= 0.0) {
        return Err(config(
            "voxel_m",
            format!(
                "must be a finite number ≥ 0 (m; 0 = off), got {}",
                cfg.voxel_m
            ),
        ));
    }
    if cfg.max_points == 0 {
        return Err(config("max_points", "must be at least 1"));
    }
    Ok(())
}

/// Reads `cfg.path` (resolved against the working directory) and applies the depth range and
/// voxel down-sampling.
pub fn load(cfg: &SceneFileConfig) -> Result<Vec<Vec3>, ScanError> {
    load_path(&resolve_path(&cfg.path), cfg)
}

/// [`load`] from an already resolved `path` (`cfg.path` still chooses the format when `auto`).
pub fn load_path(path: &Path, cfg: &SceneFileConfig) -> Result<Vec<Vec3>, ScanError> {
    validate(cfg)?;
    let format = file_format(cfg)?;
    let file = open_bounded(path, MAX_DATA_BYTES)?;
    let mut reader = BufReader::with_capacity(1 << 16, file);
    let mut points = match format {
        Format::Ply => read_ply(&mut reader, path, cfg.max_points)?,
        _ => read_xyz(&mut reader, path, cfg.max_points)?,
    };
    if let Some(range) = cfg.depth_range_m {
        let read = points.len();
        crop_depth(&mut points, range);
        if points.is_empty() {
            return Err(ScanError::AllFiltered {
                path: path.to_path_buf(),
                range,
                read,
            });
        }
    }
    if cfg.voxel_m > 0.0 {
        points = voxel_downsample(&points, cfg.voxel_m)?;
    }
    Ok(points)
}

/// Keeps the points with `min ≤ z ≤ max` (camera depth), in order.
pub fn crop_depth(points: &mut Vec<Vec3>, [min, max]: [f64; 2]) {
    points.retain(|p| p.z >= min && p.z <= max);
}

/// One point per occupied voxel of edge `edge_m` (voxel `floor(p / edge_m)`), the centroid of
/// its points, sorted by voxel index (x, then y, then z).
pub fn voxel_downsample(points: &[Vec3], edge_m: f64) -> Result<Vec<Vec3>, ScanError> {
    let mut keyed = Vec::with_capacity(points.len());
    for p in points {
        let mut key = [0i64; 3];
        for (k, c) in key.iter_mut().zip([p.x, p.y, p.z]) {
            let q = (c / edge_m).floor();
            if q.is_nan() || q.abs() >= MAX_VOXEL_INDEX {
                return Err(ScanError::VoxelOverflow {
                    point: *p,
                    edge: edge_m,
                });
            }
            *k = q as i64;
        }
        keyed.push((key, *p));
    }
    // Stable: within a voxel the points are summed in file order, so the output is bit-for-bit
    // reproducible.
    keyed.sort_by_key(|(k, _)| *k);
    let mut out = Vec::new();
    let mut i = 0;
    while i < keyed.len() {
        let key = keyed[i].0;
        let (mut sum, mut n) = ([0.0f64; 3], 0usize);
        while i < keyed.len() && keyed[i].0 == key {
            let p = keyed[i].1;
            sum = [sum[0] + p.x, sum[1] + p.y, sum[2] + p.z];
            n += 1;
            i += 1;
        }
        let n = n as f64;
        out.push(Vec3::new(sum[0] / n, sum[1] / n, sum[2] / n));
    }
    Ok(out)
}

// ---------------------------------------------------------------------------------------------
// XYZ

/// The first three fields of a data line, as (byte offset, text); a field between two commas
/// (or before a leading comma) is empty. Returns how many were found.
fn first_fields(line: &str) -> ([(usize, &str); 3], usize) {
    let mut out = [(0, ""); 3];
    let mut n = 0;
    let mut start: Option<usize> = None;
    // A comma since the last field (or the line's start): a second one delimits an empty field.
    let mut comma = false;
    for (i, c) in line.char_indices() {
        if n == 3 {
            return (out, n);
        }
        if c == ',' || c.is_whitespace() {
            if let Some(s) = start.take() {
                out[n] = (s, &line[s..i]);
                n += 1;
                comma = false;
                if n == 3 {
                    return (out, n);
                }
            }
            if c == ',' {
                if comma || n == 0 {
                    out[n] = (i, "");
                    n += 1;
                }
                comma = true;
            }
        } else if start.is_none() {
            start = Some(i);
        }
    }
    if let Some(s) = start
        && n < 3
    {
        out[n] = (s, &line[s..]);
        n += 1;
    }
    (out, n)
}

/// Reads an XYZ text: one point per line, `x y z` separated by spaces, tabs or commas, further
/// columns ignored, blank lines and lines starting with `#` skipped. `path` names errors.
pub fn read_xyz(
    reader: &mut impl BufRead,
    path: &Path,
    max_points: usize,
) -> Result<Vec<Vec3>, ScanError> {
    let err = |line: usize, column: Option<usize>, reason: String| ScanError::Xyz {
        path: path.to_path_buf(),
        line,
        column,
        reason,
    };
    let mut points = Vec::new();
    let mut buf = Vec::new();
    let mut line_no = 0;
    loop {
        buf.clear();
        let n = reader
            .read_until(b'\n', &mut buf)
            .map_err(|source| ScanError::Io {
                path: path.to_path_buf(),
                source,
            })?;
        if n == 0 {
            break;
        }
        line_no += 1;
        let text = std::str::from_utf8(&buf).map_err(|e| {
            let col = String::from_utf8_lossy(&buf[..e.valid_up_to()])
                .chars()
                .count()
                + 1;
            err(line_no, Some(col), "not UTF-8 text".into())
        })?;
        let text = text.trim_end_matches(['\n', '\r']);
        let data = text.trim_start();
        if data.is_empty() || data.starts_with('#') {
            continue;
        }
        let column = |byte: usize| text[..byte].chars().count() + 1;
        let (fields, found) = first_fields(text);
        let mut v = [0.0; 3];
        for ((slot, &(at, tok)), axis) in v.iter_mut().zip(&fields[..found]).zip(["x", "y", "z"]) {
            if tok.is_empty() {
                return Err(err(
                    line_no,
                    Some(column(at)),
                    format!("empty field ({axis})"),
                ));
            }
            let x: f64 = tok.parse().map_err(|_| {
                err(
                    line_no,
                    Some(column(at)),
                    format!("`{tok}` is not a number ({axis})"),
                )
            })?;
            if !x.is_finite() {
                return Err(err(
                    line_no,
                    Some(column(at)),
                    format!("{axis} = {tok} is not finite"),
                ));
            }
            *slot = x;
        }
        if found < 3 {
            let hint = if found == 1 && fields[0].1.parse::<u64>().is_ok() {
                " (a point-count line, as some .pts files start with? comment it out with `#`)"
            } else {
                ""
            };
            return Err(err(
                line_no,
                None,
                format!("expected 3 numbers (x y z), found {found}{hint}"),
            ));
        }
        if points.len() == max_points {
            return Err(ScanError::TooManyPoints {
                path: path.to_path_buf(),
                limit: max_points,
                declared: None,
            });
        }
        points.push(Vec3::new(v[0], v[1], v[2]));
    }
    if points.is_empty() {
        return Err(ScanError::NoPoints {
            path: path.to_path_buf(),
            why: if line_no == 0 {
                "the file is empty"
            } else {
                "only blank and `#` comment lines"
            },
        });
    }
    Ok(points)
}

// ---------------------------------------------------------------------------------------------
// PLY

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Encoding {
    Ascii,
    LittleEndian,
    BigEndian,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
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
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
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

    /// Decodes `b[..self.size()]`.
    fn decode(self, b: &[u8; 8], big: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:literal) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                if big {
                    <$t>::from_be_bytes(a) as f64
                } else {
                    <$t>::from_le_bytes(a) as f64
                }
            }};
        }
        match self {
            Scalar::I8 => get!(i8, 1),
            Scalar::U8 => get!(u8, 1),
            Scalar::I16 => get!(i16, 2),
            Scalar::U16 => get!(u16, 2),
            Scalar::I32 => get!(i32, 4),
            Scalar::U32 => get!(u32, 4),
            Scalar::F32 => get!(f32, 4),
            Scalar::F64 => get!(f64, 8),
        }
    }
}

#[derive(Clone, Copy, Debug)]
enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    props: Vec<(String, Kind)>,
}

#[derive(Debug)]
struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    /// Lines in the header, `ply` to `end_header`.
    lines: usize,
}

/// Why one record could not be read.
enum RecordError {
    /// The data ended.
    Eof,
    /// Malformed.
    Bad(String),
    /// Reading failed.
    Io(std::io::Error),
}

fn ply_err(path: &Path, reason: impl Into<String>) -> ScanError {
    ScanError::Ply {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// A short, printable excerpt of a line for messages.
fn excerpt(bytes: &[u8]) -> String {
    let s = String::from_utf8_lossy(bytes);
    let s = s.trim_end_matches(['\n', '\r']);
    let mut out: String = s.chars().take(40).collect();
    if s.chars().count() > 40 {
        out.push('…');
    }
    out.escape_debug().to_string()
}

/// Reads the header; `None` for an empty file.
fn read_header(reader: &mut impl BufRead, path: &Path) -> Result<Option<Header>, ScanError> {
    let io = |source| ScanError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut budget = MAX_HEADER_BYTES;
    let mut buf = Vec::new();
    let mut lines = 0;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        buf.clear();
        let n = (&mut *reader)
            .take(budget)
            .read_until(b'\n', &mut buf)
            .map_err(io)?;
        budget -= n as u64;
        if n == 0 {
            if lines == 0 {
                return Ok(None);
            }
            return Err(ply_err(
                path,
                if budget == 0 {
                    "the header is longer than 1 MiB".to_string()
                } else {
                    format!("the header ends after line {lines} without `end_header`")
                },
            ));
        }
        lines += 1;
        if lines == 1 {
            if buf.trim_ascii_end() != b"ply" {
                return Err(ply_err(
                    path,
                    format!("not a PLY file: line 1 is `{}`, not `ply`", excerpt(&buf)),
                ));
            }
            continue;
        }
        let at = |reason: String| ply_err(path, format!("header line {lines}: {reason}"));
        let line =
            std::str::from_utf8(&buf).map_err(|_| at("not text (no `end_header`?)".into()))?;
        let mut words = line.split_ascii_whitespace();
        match words.next() {
            None | Some("comment" | "obj_info") => {}
            Some("format") => {
                encoding = Some(match words.next() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::LittleEndian,
                    Some("binary_big_endian") => Encoding::BigEndian,
                    other => {
                        return Err(at(format!(
                            "unknown format `{}` (ascii, binary_little_endian or binary_big_endian)",
                            other.unwrap_or("")
                        )));
                    }
                });
            }
            Some("element") => {
                let (Some(name), Some(count), None) = (words.next(), words.next(), words.next())
                else {
                    return Err(at("expected `element NAME COUNT`".into()));
                };
                let count = count
                    .parse()
                    .map_err(|_| at(format!("element count `{count}` is not a count")))?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            Some("property") => {
                let Some(element) = elements.last_mut() else {
                    return Err(at("`property` before any `element`".into()));
                };
                let ty = |w: Option<&str>| {
                    let w = w.unwrap_or("");
                    Scalar::parse(w).ok_or_else(|| at(format!("unknown property type `{w}`")))
                };
                let first = words.next();
                let kind = if first == Some("list") {
                    Kind::List {
                        count: ty(words.next())?,
                        item: ty(words.next())?,
                    }
                } else {
                    Kind::Scalar(ty(first)?)
                };
                let (Some(name), None) = (words.next(), words.next()) else {
                    return Err(at("expected `property TYPE NAME`".into()));
                };
                element.props.push((name.to_string(), kind));
            }
            Some("end_header") => break,
            Some(other) => return Err(at(format!("unknown keyword `{other}`"))),
        }
    }
    let Some(encoding) = encoding else {
        return Err(ply_err(path, "the header has no `format` line"));
    };
    Ok(Some(Header {
        encoding,
        elements,
        lines,
    }))
}

/// Reads the payload records of one element, one at a time.
struct Records<'a, R> {
    reader: &'a mut R,
    encoding: Encoding,
    /// The last line read (ascii).
    line: usize,
    buf: Vec<u8>,
}

impl<R: BufRead> Records<'_, R> {
    /// Reads one record of `el`, returning the values of the scalar properties `want` (indices).
    fn next(&mut self, el: &Element, want: [usize; 3]) -> Result<[f64; 3], RecordError> {
        match self.encoding {
            Encoding::Ascii => self.next_ascii(el, want),
            Encoding::LittleEndian => self.next_binary(el, want, false),
            Encoding::BigEndian => self.next_binary(el, want, true),
        }
    }

    fn next_ascii(&mut self, el: &Element, want: [usize; 3]) -> Result<[f64; 3], RecordError> {
        let text = loop {
            self.buf.clear();
            let n = self
                .reader
                .read_until(b'\n', &mut self.buf)
                .map_err(RecordError::Io)?;
            if n == 0 {
                return Err(RecordError::Eof);
            }
            self.line += 1;
            let text = std::str::from_utf8(&self.buf)
                .map_err(|_| RecordError::Bad("not text".into()))?
                .trim();
            if !text.is_empty() {
                break text;
            }
        };
        let mut tokens = text.split_ascii_whitespace();
        let mut used = 0;
        let mut next = |what: &str| {
            used += 1;
            tokens.next().ok_or_else(|| {
                RecordError::Bad(format!(
                    "the line ends after {} values, before {what}",
                    used - 1
                ))
            })
        };
        let mut out = [0.0; 3];
        for (i, (name, kind)) in el.props.iter().enumerate() {
            match *kind {
                Kind::Scalar(_) => {
                    let tok = next(&format!("`{name}`"))?;
                    if let Some(k) = want.iter().position(|&w| w == i) {
                        out[k] = tok.parse().map_err(|_| {
                            RecordError::Bad(format!("`{tok}` is not a number (`{name}`)"))
                        })?;
                    }
                }
                Kind::List { .. } => {
                    let tok = next(&format!("the length of list `{name}`"))?;
                    let len: usize = tok.parse().map_err(|_| {
                        RecordError::Bad(format!("list length `{tok}` of `{name}` is not a count"))
                    })?;
                    for j in 0..len {
                        next(&format!("item {j} of list `{name}`"))?;
                    }
                }
            }
        }
        if tokens.next().is_some() {
            return Err(RecordError::Bad(format!(
                "more values than the header's {} properties",
                el.props.len()
            )));
        }
        Ok(out)
    }

    fn read_scalar(&mut self, t: Scalar, big: bool) -> Result<f64, RecordError> {
        let mut b = [0u8; 8];
        self.reader
            .read_exact(&mut b[..t.size()])
            .map_err(|e| match e.kind() {
                std::io::ErrorKind::UnexpectedEof => RecordError::Eof,
                _ => RecordError::Io(e),
            })?;
        Ok(t.decode(&b, big))
    }

    fn next_binary(
        &mut self,
        el: &Element,
        want: [usize; 3],
        big: bool,
    ) -> Result<[f64; 3], RecordError> {
        let mut out = [0.0; 3];
        for (i, (name, kind)) in el.props.iter().enumerate() {
            match *kind {
                Kind::Scalar(t) => {
                    let v = self.read_scalar(t, big)?;
                    if let Some(k) = want.iter().position(|&w| w == i) {
                        out[k] = v;
                    }
                }
                Kind::List { count, item } => {
                    let len = self.read_scalar(count, big)?;
                    if !(len >= 0.0 && len.fract() == 0.0) {
                        return Err(RecordError::Bad(format!("list `{name}` has length {len}")));
                    }
                    let bytes = len as u64 * item.size() as u64;
                    let skipped =
                        std::io::copy(&mut (&mut *self.reader).take(bytes), &mut std::io::sink())
                            .map_err(RecordError::Io)?;
                    if skipped < bytes {
                        return Err(RecordError::Eof);
                    }
                }
            }
        }
        Ok(out)
    }
}

/// Reads the vertex positions of a PLY file (ascii, binary little- or big-endian): properties
/// `x`, `y`, `z` of element `vertex`, float or double; other properties and elements are
/// skipped, and elements after `vertex` are not read. `path` names errors.
pub fn read_ply(
    reader: &mut impl BufRead,
    path: &Path,
    max_points: usize,
) -> Result<Vec<Vec3>, ScanError> {
    let Some(header) = read_header(reader, path)? else {
        return Err(ScanError::NoPoints {
            path: path.to_path_buf(),
            why: "the file is empty",
        });
    };
    let Some(vi) = header.elements.iter().position(|e| e.name == "vertex") else {
        return Err(ply_err(path, "the header has no `vertex` element"));
    };
    let vertex = &header.elements[vi];
    let mut want = [0; 3];
    for (slot, axis) in want.iter_mut().zip(["x", "y", "z"]) {
        let Some(i) = vertex.props.iter().position(|(n, _)| n == axis) else {
            return Err(ply_err(
                path,
                format!("the vertex element has no property `{axis}`"),
            ));
        };
        match vertex.props[i].1 {
            Kind::Scalar(Scalar::F32 | Scalar::F64) => *slot = i,
            _ => {
                return Err(ply_err(
                    path,
                    format!("vertex property `{axis}` is not float or double"),
                ));
            }
        }
    }
    if vertex.count == 0 {
        return Err(ScanError::NoPoints {
            path: path.to_path_buf(),
            why: "the header declares 0 vertices",
        });
    }
    if vertex.count > max_points {
        return Err(ScanError::TooManyPoints {
            path: path.to_path_buf(),
            limit: max_points,
            declared: Some(vertex.count),
        });
    }
    let mut records = Records {
        reader,
        encoding: header.encoding,
        line: header.lines,
        buf: Vec::new(),
    };
    let ascii = header.encoding == Encoding::Ascii;
    // Where a record is: "vertex 3", plus its line in ascii files.
    let locate = |what: String, line: usize| {
        if ascii {
            format!("{what} (line {line})")
        } else {
            what
        }
    };
    let to_error = |e: RecordError, at: String, eof: String| match e {
        RecordError::Io(source) => ScanError::Io {
            path: path.to_path_buf(),
            source,
        },
        RecordError::Eof => ply_err(path, eof),
        RecordError::Bad(reason) => ply_err(path, format!("{at}: {reason}")),
    };
    for el in &header.elements[..vi] {
        for i in 0..el.count {
            records.next(el, [usize::MAX; 3]).map_err(|e| {
                let eof = format!(
                    "truncated: the header declares {} `{}` elements before the vertices, the \
                     data ends in element {i}",
                    el.count, el.name
                );
                to_error(
                    e,
                    locate(format!("`{}` element {i}", el.name), records.line),
                    eof,
                )
            })?;
        }
    }
    let mut points = Vec::with_capacity(vertex.count.min(1 << 20));
    for i in 0..vertex.count {
        let [x, y, z] = records.next(vertex, want).map_err(|e| {
            let eof = format!(
                "truncated: the header declares {} vertices, the data ends in vertex {i}",
                vertex.count
            );
            to_error(e, locate(format!("vertex {i}"), records.line), eof)
        })?;
        if !(x.is_finite() && y.is_finite() && z.is_finite()) {
            return Err(ply_err(
                path,
                format!(
                    "{} has a non-finite coordinate ({x}, {y}, {z})",
                    locate(format!("vertex {i}"), records.line)
                ),
            ));
        }
        points.push(Vec3::new(x, y, z));
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    use seebelow_geometry::io::{PlyFormat, write_points_ply, write_points_ply_as};

    fn write(dir: &tempfile::TempDir, name: &str, bytes: &[u8]) -> PathBuf {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    }

    fn cfg(path: &Path) -> SceneFileConfig {
        SceneFileConfig {
            path: path.to_str().unwrap().to_string(),
            ..SceneFileConfig::default()
        }
    }

    fn read(path: &Path) -> Result<Vec<Vec3>, ScanError> {
        load(&cfg(path))
    }

    /// The error's message, checked to name the file.
    fn message(path: &Path, r: Result<Vec<Vec3>, ScanError>) -> String {
        let m = r.unwrap_err().to_string();
        assert!(m.contains(path.to_str().unwrap()), "no path in: {m}");
        m
    }

    fn v(x: f64, y: f64, z: f64) -> Vec3 {
        Vec3::new(x, y, z)
    }

    #[test]
    fn ascii_ply_with_comments_extra_properties_crlf_and_faces() {
        let dir = tempfile::tempdir().unwrap();
        let text = "ply\r\nformat ascii 1.0\r\ncomment made by hand\r\nobj_info scanner\r\n\
                    element vertex 3\r\nproperty float x\r\nproperty float y\r\n\
                    property float z\r\nproperty uchar red\r\nproperty uchar green\r\n\
                    property uchar blue\r\nelement face 1\r\n\
                    property list uchar int vertex_indices\r\nend_header\r\n\
                    0.5 -1.25 2 255 0 0\r\n1e-3 0 0.75 0 255 0\r\n-0 3.5 -2.5 0 0 255\r\n\
                    3 0 1 2\r\n";
        let p = write(&dir, "a.ply", text.as_bytes());
        assert_eq!(
            read(&p).unwrap(),
            vec![v(0.5, -1.25, 2.0), v(0.001, 0.0, 0.75), v(0.0, 3.5, -2.5)]
        );
    }

    /// RealSense Viewer's layout: float xyz, uchar colours, then a face list (ignored).
    #[test]
    fn binary_little_endian_ply_with_colours_and_faces() {
        let dir = tempfile::tempdir().unwrap();
        let mut b = b"ply\nformat binary_little_endian 1.0\ncomment Created by RealSense\n\
                      element vertex 2\nproperty float x\nproperty float y\nproperty float z\n\
                      property uchar red\nproperty uchar green\nproperty uchar blue\n\
                      element face 1\nproperty list uchar int vertex_indices\nend_header\n"
            .to_vec();
        // 1.0, 0.5, -2.0 / 0.25, 0, 3.0 as little-endian IEEE singles, each with a colour.
        b.extend([0, 0, 0x80, 0x3f, 0, 0, 0, 0x3f, 0, 0, 0, 0xc0, 10, 20, 30]);
        b.extend([0, 0, 0x80, 0x3e, 0, 0, 0, 0, 0, 0, 0x40, 0x40, 40, 50, 60]);
        b.extend([3, 0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0]);
        let p = write(&dir, "rs.ply", &b);
        assert_eq!(
            read(&p).unwrap(),
            vec![v(1.0, 0.5, -2.0), v(0.25, 0.0, 3.0)]
        );
    }

    /// Big-endian, mixed double and float, a list property inside the vertex and an element
    /// before it: every byte written out by hand.
    #[test]
    fn binary_big_endian_ply_written_by_hand() {
        let dir = tempfile::tempdir().unwrap();
        let mut b = b"ply\nformat binary_big_endian 1.0\nelement camera 1\nproperty uchar id\n\
                      element vertex 2\nproperty double x\nproperty float y\nproperty double z\n\
                      property list uchar ushort tags\nproperty short confidence\nend_header\n"
            .to_vec();
        b.push(7); // camera 0
        // vertex 0: x = 1.5, y = -0.5, z = 0.125, tags [1, 2], confidence 300.
        b.extend([0x3f, 0xf8, 0, 0, 0, 0, 0, 0]);
        b.extend([0xbf, 0, 0, 0]);
        b.extend([0x3f, 0xc0, 0, 0, 0, 0, 0, 0]);
        b.extend([2, 0, 1, 0, 2]);
        b.extend([0x01, 0x2c]);
        // vertex 1: x = -2, y = 4, z = 1000, tags [], confidence -1.
        b.extend([0xc0, 0, 0, 0, 0, 0, 0, 0]);
        b.extend([0x40, 0x80, 0, 0]);
        b.extend([0x40, 0x8f, 0x40, 0, 0, 0, 0, 0]);
        b.push(0);
        b.extend([0xff, 0xff]);
        let p = write(&dir, "be.ply", &b);
        assert_eq!(
            read(&p).unwrap(),
            vec![v(1.5, -0.5, 0.125), v(-2.0, 4.0, 1000.0)]
        );
    }

    #[test]
    fn the_geometry_writers_round_trip_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let pts = vec![
            v(0.1, -0.2, 0.3),
            v(1.0 / 3.0, std::f64::consts::PI, -1e-7),
            v(123.456789012345, -0.0, 5e-324),
        ];
        let normals = vec![Vec3::Z; 3];
        let le = dir.path().join("scan.ply");
        write_points_ply(&le, &pts, None).unwrap();
        assert_eq!(read(&le).unwrap(), pts);
        let with_normals = dir.path().join("normals.ply");
        write_points_ply(&with_normals, &pts, Some(&normals)).unwrap();
        assert_eq!(read(&with_normals).unwrap(), pts);
        let ascii = dir.path().join("ascii.ply");
        write_points_ply_as(&ascii, &pts, Some(&normals), PlyFormat::Ascii).unwrap();
        assert_eq!(read(&ascii).unwrap(), pts);
    }

    #[test]
    fn xyz_with_comments_commas_tabs_and_extra_columns() {
        let dir = tempfile::tempdir().unwrap();
        let text = "# exported scan\n\n  # indented comment\n1 2 3\n4.5,\t-6, 7e-1 255 255 0\n\
                    \t-1\t-2\t-3\t0 0 1\r\n0.25 , 0.5 ,0.75,\n";
        for name in ["s.xyz", "s.TXT", "s.pts"] {
            let p = write(&dir, name, text.as_bytes());
            assert_eq!(
                read(&p).unwrap(),
                vec![
                    v(1.0, 2.0, 3.0),
                    v(4.5, -6.0, 0.7),
                    v(-1.0, -2.0, -3.0),
                    v(0.25, 0.5, 0.75)
                ],
                "{name}"
            );
        }
    }

    #[test]
    fn format_overrides_the_extension_and_unknown_extensions_are_config_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(&dir, "cloud.dat", b"1 2 3\n");
        let e = read(&p).unwrap_err();
        assert_eq!(e.config_key(), "format");
        let c = SceneFileConfig {
            format: Format::Xyz,
            ..cfg(&p)
        };
        assert_eq!(load(&c).unwrap(), vec![v(1.0, 2.0, 3.0)]);
        // An XYZ file read as PLY is not a PLY file.
        let c = SceneFileConfig {
            format: Format::Ply,
            ..cfg(&p)
        };
        let m = message(&p, load(&c));
        assert!(m.contains("not a PLY file"), "{m}");
    }

    #[test]
    fn depth_range_keeps_the_points_inside_it_inclusive() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            &dir,
            "d.xyz",
            b"0 0 0.1\n1 0 0.3\n2 0 0.5\n3 0 0.7\n4 0 0.9\n5 0 0.2999\n6 0 0.7001\n",
        );
        let c = SceneFileConfig {
            depth_range_m: Some([0.3, 0.7]),
            ..cfg(&p)
        };
        assert_eq!(
            load(&c).unwrap(),
            vec![v(1.0, 0.0, 0.3), v(2.0, 0.0, 0.5), v(3.0, 0.0, 0.7)]
        );
        let c = SceneFileConfig {
            depth_range_m: Some([2.0, 3.0]),
            ..cfg(&p)
        };
        let e = load(&c).unwrap_err();
        assert_eq!(e.config_key(), "depth_range_m");
        assert!(e.to_string().contains("7 points read"), "{e}");
    }

    #[test]
    fn voxel_downsampling_of_a_lattice_gives_the_voxel_centroids_in_key_order() {
        // A 4 × 4 × 2 lattice of spacing 5 mm, offset so that each 1 cm voxel holds 2 × 2 × 2
        // points: 4 voxels, with centroids at (±5 mm, ±5 mm, 5 mm); plus a lone point.
        let c = [-0.0075, -0.0025, 0.0025, 0.0075];
        let mut pts = Vec::new();
        for &z in &[0.0025, 0.0075] {
            for &y in &c {
                for &x in &c {
                    pts.push(v(x, y, z));
                }
            }
        }
        pts.push(v(0.123, 0.0, 0.0));
        let expected = [
            v(-0.005, -0.005, 0.005),
            v(-0.005, 0.005, 0.005),
            v(0.005, -0.005, 0.005),
            v(0.005, 0.005, 0.005),
            v(0.123, 0.0, 0.0),
        ];
        let check = |out: Vec<Vec3>| {
            assert_eq!(out.len(), expected.len(), "{out:?}");
            for (a, b) in out.iter().zip(&expected) {
                let d = (a.x - b.x)
                    .abs()
                    .max((a.y - b.y).abs())
                    .max((a.z - b.z).abs());
                assert!(d < 1e-12, "{a:?} vs {b:?}");
            }
        };
        check(voxel_downsample(&pts, 0.01).unwrap());
        // Input order does not change the output's order.
        let mut reversed = pts.clone();
        reversed.reverse();
        check(voxel_downsample(&reversed, 0.01).unwrap());
        // Through the config, from a file.
        let dir = tempfile::tempdir().unwrap();
        let text: String = pts
            .iter()
            .map(|p| format!("{} {} {}\n", p.x, p.y, p.z))
            .collect();
        let p = write(&dir, "lattice.xyz", text.as_bytes());
        let c = SceneFileConfig {
            voxel_m: 0.01,
            ..cfg(&p)
        };
        check(load(&c).unwrap());
        // Off: every point, in file order.
        assert_eq!(read(&p).unwrap(), pts);
        let e = voxel_downsample(&[v(1e300, 0.0, 0.0)], 0.01).unwrap_err();
        assert_eq!(e.config_key(), "voxel_m");
    }

    #[test]
    fn truncated_ply_names_the_vertex() {
        let dir = tempfile::tempdir().unwrap();
        let head = "ply\nformat binary_little_endian 1.0\nelement vertex 3\n\
                    property double x\nproperty double y\nproperty double z\nend_header\n";
        let mut b = head.as_bytes().to_vec();
        b.extend(std::iter::repeat_n(0u8, 24 * 2 + 12)); // 2.5 vertices
        let p = write(&dir, "cut.ply", &b);
        let m = message(&p, read(&p));
        assert!(
            m.contains("truncated") && m.contains("ends in vertex 2"),
            "{m}"
        );
        // The recorder's own file, cut short by a crash.
        let full = dir.path().join("scan.ply");
        write_points_ply(&full, &[v(1.0, 2.0, 3.0); 5], None).unwrap();
        let bytes = std::fs::read(&full).unwrap();
        let p = write(&dir, "scan-cut.ply", &bytes[..bytes.len() - 30]);
        let m = message(&p, read(&p));
        assert!(
            m.contains("declares 5 vertices") && m.contains("vertex 3"),
            "{m}"
        );
        // Ascii: the header declares 3, the file holds 2 lines.
        let p = write(
            &dir,
            "cut-ascii.ply",
            b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
              property float z\nend_header\n1 2 3\n4 5 6\n",
        );
        let m = message(&p, read(&p));
        assert!(m.contains("vertex 2"), "{m}");
        // Ascii: a short line.
        let p = write(
            &dir,
            "short.ply",
            b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
              property float z\nend_header\n1 2 3\n4 5\n",
        );
        let m = message(&p, read(&p));
        assert!(
            m.contains("vertex 1 (line 9)") && m.contains("before `z`"),
            "{m}"
        );
    }

    #[test]
    fn non_finite_coordinates_are_refused_with_their_location() {
        let dir = tempfile::tempdir().unwrap();
        let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n\
                      property float y\nproperty float z\nend_header\n"
            .to_vec();
        for p in [[0.0f32, 0.0, 1.0], [0.0, f32::NAN, 1.0], [0.0, 0.0, 1.0]] {
            for c in p {
                b.extend(c.to_le_bytes());
            }
        }
        let p = write(&dir, "nan.ply", &b);
        let m = message(&p, read(&p));
        assert!(m.contains("vertex 1 has a non-finite coordinate"), "{m}");
        let p = write(
            &dir,
            "inf.ply",
            b"ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\nproperty double y\n\
              property double z\nend_header\n0 0 1\n0 inf 1\n",
        );
        let m = message(&p, read(&p));
        assert!(m.contains("vertex 1 (line 9) has a non-finite"), "{m}");
        let p = write(&dir, "nan.xyz", b"# x y z\n0 0 1\n0 0 1\n1,NaN,2\n");
        let m = message(&p, read(&p));
        assert!(
            m.contains(":4:3:") && m.contains("y = NaN is not finite"),
            "{m}"
        );
        let p = write(&dir, "inf.xyz", b"1 2 -inf\n");
        let m = message(&p, read(&p));
        assert!(m.contains(":1:5:") && m.contains('z'), "{m}");
    }

    #[test]
    fn empty_header_only_and_comment_only_files_have_no_points() {
        let dir = tempfile::tempdir().unwrap();
        for name in ["empty.ply", "empty.xyz"] {
            let p = write(&dir, name, b"");
            let m = message(&p, read(&p));
            assert!(m.contains("no points") && m.contains("empty"), "{m}");
        }
        let p = write(&dir, "comments.xyz", b"# nothing\n\n   \n");
        let m = message(&p, read(&p));
        assert!(m.contains("no points"), "{m}");
        let p = write(
            &dir,
            "zero.ply",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\n\
              property float y\nproperty float z\nend_header\n",
        );
        let m = message(&p, read(&p));
        assert!(m.contains("no points") && m.contains("0 vertices"), "{m}");
        // A header that promises vertices and no data: truncated at the first.
        let p = write(
            &dir,
            "header-only.ply",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\n\
              property float y\nproperty float z\nend_header\n",
        );
        let m = message(&p, read(&p));
        assert!(m.contains("truncated") && m.contains("vertex 0"), "{m}");
        // A header cut before `end_header`.
        let p = write(
            &dir,
            "no-end.ply",
            b"ply\nformat ascii 1.0\nelement vertex 4\n",
        );
        let m = message(&p, read(&p));
        assert!(m.contains("after line 3 without `end_header`"), "{m}");
    }

    #[test]
    fn garbage_and_bad_numbers_are_located() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(&dir, "garbage.ply", b"hello world\nthis is not a cloud\n");
        let m = message(&p, read(&p));
        assert!(
            m.contains("not a PLY file") && m.contains("hello world"),
            "{m}"
        );
        let p = write(&dir, "garbage.xyz", b"hello world\nthis is not a cloud\n");
        let m = message(&p, read(&p));
        assert!(
            m.contains(":1:1:") && m.contains("`hello` is not a number (x)"),
            "{m}"
        );
        let p = write(&dir, "bad.xyz", b"1 2 3\n# ok\n\t4, 5.0.1, 6\n");
        let m = message(&p, read(&p));
        assert!(
            m.contains(":3:5:") && m.contains("`5.0.1` is not a number (y)"),
            "{m}"
        );
        let p = write(&dir, "few.xyz", b"1 2 3\n4 5\n");
        let m = message(&p, read(&p));
        assert!(
            m.contains(":2:") && m.contains("expected 3 numbers (x y z), found 2"),
            "{m}"
        );
        let p = write(&dir, "hole.csv.txt", b"1,,2,3\n");
        let m = message(&p, read(&p));
        assert!(m.contains(":1:3:") && m.contains("empty field (y)"), "{m}");
        let p = write(&dir, "count.pts", b"2\n1 2 3\n4 5 6\n");
        let m = message(&p, read(&p));
        assert!(m.contains(":1:") && m.contains("point-count line"), "{m}");
        let p = write(&dir, "binary.xyz", &[0x31, 0x20, 0xff, 0xfe, 0x0a]);
        let m = message(&p, read(&p));
        assert!(m.contains(":1:3:") && m.contains("UTF-8"), "{m}");
        let p = write(
            &dir,
            "bad.ply",
            b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
              property float z\nend_header\n1 2 3\n4 five 6\n",
        );
        let m = message(&p, read(&p));
        assert!(
            m.contains("vertex 1 (line 9): `five` is not a number (`y`)"),
            "{m}"
        );
        let p = write(
            &dir,
            "long.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
              property float z\nend_header\n1 2 3 4\n",
        );
        let m = message(&p, read(&p));
        assert!(m.contains("vertex 0 (line 8): more values"), "{m}");
        let p = write(
            &dir,
            "keyword.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nbogus\nend_header\n",
        );
        let m = message(&p, read(&p));
        assert!(m.contains("header line 5: unknown keyword `bogus`"), "{m}");
        let p = write(
            &dir,
            "noz.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
              end_header\n1 2\n",
        );
        let m = message(&p, read(&p));
        assert!(m.contains("no property `z`"), "{m}");
        let p = write(
            &dir,
            "intx.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty int x\nproperty float y\n\
              property float z\nend_header\n1 2 3\n",
        );
        let m = message(&p, read(&p));
        assert!(m.contains("`x` is not float or double"), "{m}");
        let p = dir.path().join("missing.xyz");
        let m = message(&p, read(&p));
        assert!(m.contains("cannot read"), "{m}");
        let m = message(dir.path(), {
            let c = SceneFileConfig {
                format: Format::Xyz,
                ..cfg(dir.path())
            };
            load(&c)
        });
        assert!(m.contains("not a regular file"), "{m}");
    }

    #[test]
    fn max_points_is_checked_before_reading_ply_and_while_reading_xyz() {
        let dir = tempfile::tempdir().unwrap();
        // The header alone is enough to refuse: no vertex data follows.
        let p = write(
            &dir,
            "big.ply",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000\n\
              property float x\nproperty float y\nproperty float z\nend_header\n",
        );
        let c = SceneFileConfig {
            max_points: 10,
            ..cfg(&p)
        };
        let e = load(&c).unwrap_err();
        assert_eq!(e.config_key(), "max_points");
        assert!(e.to_string().contains("declares 1000000000"), "{e}");
        let p = write(
            &dir,
            "six.xyz",
            b"0 0 0\n0 0 1\n0 0 2\n0 0 3\n0 0 4\n0 0 5\n",
        );
        let c = SceneFileConfig {
            max_points: 5,
            ..cfg(&p)
        };
        let e = load(&c).unwrap_err();
        assert_eq!(e.config_key(), "max_points");
        let c = SceneFileConfig {
            max_points: 6,
            ..cfg(&p)
        };
        assert_eq!(load(&c).unwrap().len(), 6);
    }

    #[test]
    fn config_values_are_validated_by_key() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(&dir, "ok.xyz", b"0 0 0.5\n");
        let key = |c: SceneFileConfig| validate(&c).unwrap_err().config_key();
        for r in [
            [0.5, 0.5],
            [0.7, 0.2],
            [f64::NAN, 1.0],
            [0.0, f64::INFINITY],
        ] {
            let c = SceneFileConfig {
                depth_range_m: Some(r),
                ..cfg(&p)
            };
            assert_eq!(key(c), "depth_range_m", "{r:?}");
        }
        let c = SceneFileConfig {
            depth_range_m: Some([0.1, 1.0]),
            frame: Frame::Base,
            ..cfg(&p)
        };
        assert_eq!(key(c), "depth_range_m");
        for bad in [-0.001, f64::NAN, f64::INFINITY] {
            let c = SceneFileConfig {
                voxel_m: bad,
                ..cfg(&p)
            };
            assert_eq!(key(c), "voxel_m");
        }
        let c = SceneFileConfig {
            max_points: 0,
            ..cfg(&p)
        };
        assert_eq!(key(c), "max_points");
        assert_eq!(key(SceneFileConfig::default()), "path");
        let c = SceneFileConfig {
            depth_range_m: Some([0.1, 1.0]),
            voxel_m: 0.002,
            ..cfg(&p)
        };
        assert!(validate(&c).is_ok());
    }
}
