//! What crosses between Rust and Python: the config's keyword arguments (TOML → Python), the
//! grid and the history packed as bytes for NumPy, and the checks on what the user's methods
//! return (a cell index, an N × 3 estimate).

use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyList, PyString};
use seebelow_sdk::toml;
use seebelow_sdk::{CellEstimate, GridView, Observation, Proposal};

/// Columns of one row of `grid.cells`: point x, y, z (m), normal x, y, z, validity (0 or 1).
pub const GRID_COLUMNS: usize = 7;
/// Columns of one packed history row: stiffness (N/m), hit (0 or 1), contact x, y, z (m),
/// deepest x, y, z (m), max force (N), displacement (m), duration (s). The cell index travels
/// beside it, as an int64 array.
pub const HISTORY_COLUMNS: usize = 11;

/// Appends `values` to `out` as native-endian float64 bytes (what `numpy.frombuffer` reads).
fn push_f64(out: &mut Vec<u8>, values: &[f64]) {
    for v in values {
        out.extend_from_slice(&v.to_ne_bytes());
    }
}

/// The grid's cells as an `N × 7` row-major float64 buffer (see [`GRID_COLUMNS`]).
pub fn pack_grid(grid: &GridView<'_>) -> Vec<u8> {
    let mut out = Vec::with_capacity(grid.cells.len() * GRID_COLUMNS * 8);
    for c in grid.cells {
        let (p, n) = (c.point, c.normal);
        push_f64(
            &mut out,
            &[
                p.x,
                p.y,
                p.z,
                n.x,
                n.y,
                n.z,
                f64::from(u8::from(c.valid != 0)),
            ],
        );
    }
    out
}

/// One observation's row of the history block (see [`HISTORY_COLUMNS`]).
pub fn observation_row(o: &Observation) -> [f64; HISTORY_COLUMNS] {
    [
        o.stiffness,
        f64::from(u8::from(o.hit != 0)),
        o.contact.x,
        o.contact.y,
        o.contact.z,
        o.deepest.x,
        o.deepest.y,
        o.deepest.z,
        o.max_force,
        o.displacement,
        o.duration,
    ]
}

/// The history as (cells: int64 bytes, block: `n × 11` float64 bytes).
pub fn pack_history(history: &[Observation]) -> (Vec<u8>, Vec<u8>) {
    let mut cells = Vec::with_capacity(history.len() * 8);
    let mut block = Vec::with_capacity(history.len() * HISTORY_COLUMNS * 8);
    for o in history {
        cells.extend_from_slice(&i64::from(o.cell).to_ne_bytes());
        push_f64(&mut block, &observation_row(o));
    }
    (cells, block)
}

/// A TOML value as the Python value it reads as: integers → `int`, floats → `float`, strings
/// → `str`, booleans → `bool`, arrays → `list`, tables → `dict`, dates and times → their TOML
/// text (`str`).
pub fn toml_to_py<'py>(py: Python<'py>, value: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match value {
        toml::Value::String(s) => PyString::new(py, s).into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(f) => PyFloat::new(py, *f).into_any(),
        toml::Value::Boolean(b) => PyBool::new(py, *b).to_owned().into_any(),
        toml::Value::Datetime(d) => PyString::new(py, &d.to_string()).into_any(),
        toml::Value::Array(items) => {
            let list = PyList::empty(py);
            for item in items {
                list.append(toml_to_py(py, item)?)?;
            }
            list.into_any()
        }
        toml::Value::Table(table) => table_to_py(py, table)?.into_any(),
    })
}

/// A TOML table as a Python `dict` (keys in the table's order), values by [`toml_to_py`].
pub fn table_to_py<'py>(py: Python<'py>, table: &toml::Table) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    for (k, v) in table {
        dict.set_item(k, toml_to_py(py, v)?)?;
    }
    Ok(dict)
}

/// What `propose` returned, checked against the grid: `None` is [`Proposal::Exhausted`], an
/// integer (Python's or NumPy's) is a cell that must exist and be valid. `Err` says why not.
pub fn proposal_from(value: &Bound<'_, PyAny>, grid: &GridView<'_>) -> Result<Proposal, String> {
    if value.is_none() {
        return Ok(Proposal::Exhausted);
    }
    let describe = || {
        let repr = value
            .repr()
            .map_or_else(|_| "?".to_string(), |r| r.to_string());
        let kind = value
            .get_type()
            .name()
            .map_or_else(|_| "?".to_string(), |n| n.to_string());
        format!("{repr} ({kind})")
    };
    if value.is_instance_of::<PyBool>() {
        return Err(format!(
            "returned {}: return a cell index (an int) or None when no cell is left",
            describe()
        ));
    }
    let Ok(index) = value.extract::<i64>() else {
        return Err(format!(
            "returned {}: return a cell index (an int) or None when no cell is left",
            describe()
        ));
    };
    let n = grid.cells.len();
    let cell = usize::try_from(index)
        .ok()
        .and_then(|i| grid.cells.get(i).map(|c| (i, c)));
    let Some((i, c)) = cell else {
        return Err(format!(
            "returned cell {index}, but the grid has {n} cells (indices 0 to {})",
            n.saturating_sub(1)
        ));
    };
    if c.valid == 0 {
        return Err(format!(
            "returned cell {i} (u = {}, v = {}), which is masked out (validity 0): propose only cells where grid.valid is true",
            c.u, c.v
        ));
    }
    u32::try_from(i)
        .map(Proposal::Cell)
        .map_err(|_| format!("returned cell {i}, beyond the ABI's u32 indices"))
}

/// The estimate from a float64 array's shape and bytes: `n` rows of (mean, std, p_tumor),
/// finite, std ≥ 0 and p_tumor in [0, 1]. `Err` says which row and why.
pub fn estimate_from(shape: &[usize], bytes: &[u8], n: usize) -> Result<Vec<CellEstimate>, String> {
    if shape != [n, 3] {
        let shape: Vec<String> = shape.iter().map(usize::to_string).collect();
        return Err(format!(
            "returned an array of shape ({}), not ({n}, 3): one row (mean, std, p_tumor) per grid cell",
            shape.join(", ")
        ));
    }
    if bytes.len() != n * 3 * 8 {
        return Err(format!(
            "returned {} bytes for a ({n}, 3) float64 array",
            bytes.len()
        ));
    }
    let values: Vec<f64> = bytes
        .chunks_exact(8)
        .map(|b| f64::from_ne_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
        .collect();
    let mut out = Vec::with_capacity(n);
    for (row, v) in values.chunks_exact(3).enumerate() {
        let (mean, std, p_tumor) = (v[0], v[1], v[2]);
        for (name, x) in [("mean", mean), ("std", std), ("p_tumor", p_tumor)] {
            if !x.is_finite() {
                return Err(format!("row {row}: {name} = {x} is not finite"));
            }
        }
        if std < 0.0 {
            return Err(format!("row {row}: std = {std} is negative (N/m)"));
        }
        if !(0.0..=1.0).contains(&p_tumor) {
            return Err(format!("row {row}: p_tumor = {p_tumor} is outside [0, 1]"));
        }
        out.push(CellEstimate { mean, std, p_tumor });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use seebelow_sdk::{Grid, GridCell, GridInfo, Vec3};

    fn f64s(bytes: &[u8]) -> Vec<f64> {
        bytes
            .chunks_exact(8)
            .map(|b| f64::from_ne_bytes(b.try_into().unwrap()))
            .collect()
    }

    /// A 2 × 1 grid with hand-written cells: the second masked out.
    fn two_cells() -> Grid {
        Grid {
            info: GridInfo {
                nu: 2,
                nv: 1,
                dx: 0.002,
                dy: 0.003,
                ..GridInfo::default()
            },
            cells: vec![
                GridCell {
                    u: 0,
                    v: 0,
                    point: Vec3::new(0.5, -0.25, 0.125),
                    normal: Vec3::new(0.0, 0.6, 0.8),
                    valid: 1,
                },
                GridCell {
                    u: 1,
                    v: 0,
                    point: Vec3::new(0.502, -0.25, 0.0),
                    normal: Vec3::Z,
                    valid: 0,
                },
            ],
        }
    }

    #[test]
    fn grid_rows_are_point_normal_validity() {
        let g = two_cells();
        let packed = f64s(&pack_grid(&g.view()));
        assert_eq!(
            packed,
            [
                0.5, -0.25, 0.125, 0.0, 0.6, 0.8, 1.0, //
                0.502, -0.25, 0.0, 0.0, 0.0, 1.0, 0.0
            ]
        );
    }

    #[test]
    fn history_rows_follow_the_documented_columns() {
        let o = Observation {
            cell: 42,
            stiffness: 610.5,
            hit: 1,
            contact: Vec3::new(0.1, 0.2, 0.3),
            deepest: Vec3::new(0.1, 0.2, 0.29),
            max_force: 4.5,
            displacement: 0.01,
            duration: 1.25,
        };
        let (cells, block) = pack_history(&[o, Observation::default()]);
        assert_eq!(cells.len(), 16);
        assert_eq!(i64::from_ne_bytes(cells[..8].try_into().unwrap()), 42);
        assert_eq!(i64::from_ne_bytes(cells[8..].try_into().unwrap()), 0);
        let b = f64s(&block);
        assert_eq!(
            b[..11],
            [610.5, 1.0, 0.1, 0.2, 0.3, 0.1, 0.2, 0.29, 4.5, 0.01, 1.25]
        );
        assert_eq!(b[11..], [0.0; 11]);
    }

    #[test]
    fn estimates_of_the_wrong_shape_or_range_are_refused() {
        let bytes = |v: &[f64]| {
            let mut out = Vec::new();
            push_f64(&mut out, v);
            out
        };
        let ok = estimate_from(&[2, 3], &bytes(&[1.0, 2.0, 0.5, 3.0, 0.0, 1.0]), 2).unwrap();
        assert_eq!(
            ok,
            [
                CellEstimate {
                    mean: 1.0,
                    std: 2.0,
                    p_tumor: 0.5
                },
                CellEstimate {
                    mean: 3.0,
                    std: 0.0,
                    p_tumor: 1.0
                }
            ]
        );
        let e = estimate_from(&[3, 2], &bytes(&[0.0; 6]), 2).unwrap_err();
        assert!(e.contains("shape (3, 2), not (2, 3)"), "{e}");
        let e = estimate_from(&[2], &bytes(&[0.0; 2]), 2).unwrap_err();
        assert!(e.contains("shape (2), not (2, 3)"), "{e}");
        let e = estimate_from(&[1, 3], &bytes(&[f64::NAN, 0.0, 0.0]), 1).unwrap_err();
        assert_eq!(e, "row 0: mean = NaN is not finite");
        let e = estimate_from(&[1, 3], &bytes(&[1.0, -1.0, 0.0]), 1).unwrap_err();
        assert!(e.starts_with("row 0: std = -1 is negative"), "{e}");
        let e = estimate_from(&[2, 3], &bytes(&[0.0, 0.0, 0.0, 0.0, 0.0, 1.5]), 2).unwrap_err();
        assert_eq!(e, "row 1: p_tumor = 1.5 is outside [0, 1]");
    }

    #[test]
    fn toml_values_become_the_python_values_they_read_as() {
        crate::interp::start().unwrap();
        let table: toml::Table = toml::from_str(
            r#"
            length_scale_m = 0.004
            n_initial = 5
            kernel = "matern"
            normalize = true
            bounds = [[1e-3, 0.05], [1, 2]]
            when = 1979-05-27
            [nested]
            inner = { a = -1, b = "x" }
            "#,
        )
        .unwrap();
        Python::attach(|py| {
            let d = table_to_py(py, &table).unwrap();
            let globals = PyDict::new(py);
            globals.set_item("d", d).unwrap();
            // The expectation is written in Python: values, and that ints stay ints.
            let ok: bool = py
                .eval(
                    cr#"(d == {"length_scale_m": 0.004, "n_initial": 5, "kernel": "matern",
                          "normalize": True, "bounds": [[0.001, 0.05], [1, 2]],
                          "when": "1979-05-27", "nested": {"inner": {"a": -1, "b": "x"}}}
                        and type(d["n_initial"]) is int and type(d["length_scale_m"]) is float
                        and type(d["normalize"]) is bool and type(d["bounds"][1][0]) is int)"#,
                    Some(&globals),
                    None,
                )
                .unwrap()
                .extract()
                .unwrap();
            assert!(ok, "{}", d_repr(py, &globals));
        });
    }

    fn d_repr(py: Python<'_>, globals: &Bound<'_, PyDict>) -> String {
        py.eval(c"repr(d)", Some(globals), None)
            .and_then(|r| r.extract::<String>())
            .unwrap_or_default()
    }

    #[test]
    fn proposals_are_checked_against_the_grid() {
        crate::interp::start().unwrap();
        let g = two_cells();
        Python::attach(|py| {
            let check = |code: &std::ffi::CStr| {
                let v = py.eval(code, None, None).unwrap();
                proposal_from(&v, &g.view())
            };
            assert_eq!(check(c"None"), Ok(Proposal::Exhausted));
            assert_eq!(check(c"0"), Ok(Proposal::Cell(0)));
            let e = check(c"1").unwrap_err();
            assert!(
                e.contains("cell 1 (u = 1, v = 0), which is masked out"),
                "{e}"
            );
            let e = check(c"2").unwrap_err();
            assert_eq!(
                e,
                "returned cell 2, but the grid has 2 cells (indices 0 to 1)"
            );
            let e = check(c"-1").unwrap_err();
            assert!(e.starts_with("returned cell -1, but"), "{e}");
            let e = check(c"0.0").unwrap_err();
            assert!(
                e.starts_with("returned 0.0 (float): return a cell index"),
                "{e}"
            );
            let e = check(c"True").unwrap_err();
            assert!(e.starts_with("returned True (bool)"), "{e}");
        });
    }
}
