//! Point-cloud cleaning: validation, voxel down-sampling, statistical outlier removal,
//! k-NN normals (local PCA) and local quadratic surface fits (moving least squares).
//!
//! All lengths are in metres.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};
use std::num::NonZeroUsize;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix3, Matrix6, SymmetricEigen, Vector3, Vector6};
use seebelow_sdk::Vec3;

use crate::error::{GeometryError, Result};

/// Checks that a cloud is non-empty and every coordinate is finite.
pub fn validate_cloud(points: &[Vec3]) -> Result<()> {
    if points.is_empty() {
        return Err(GeometryError::EmptyCloud);
    }
    if let Some((index, p)) = points.iter().enumerate().find(|(_, p)| !p.is_finite()) {
        return Err(GeometryError::NonFinite {
            index,
            x: p.x,
            y: p.y,
            z: p.z,
        });
    }
    Ok(())
}

fn check_positive(name: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(GeometryError::param(
            name,
            value,
            "must be a finite number > 0",
        ))
    }
}

/// A fast, deterministic hasher for integer voxel keys (FxHash-style).
#[derive(Default, Clone, Copy)]
struct FxHasher(u64);

impl Hasher for FxHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_u64(&mut self, i: u64) {
        self.0 = (self.0.rotate_left(5) ^ i).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
    fn write_i64(&mut self, i: i64) {
        self.write_u64(i as u64);
    }
}

/// Replaces the points in each cubic voxel of edge `voxel_size` (m) by their centroid.
///
/// The output order follows the first point seen in each voxel, so it is deterministic.
pub fn voxel_downsample(points: &[Vec3], voxel_size: f64) -> Result<Vec<Vec3>> {
    validate_cloud(points)?;
    check_positive("voxel_size", voxel_size)?;
    let inv = 1.0 / voxel_size;
    let mut map: HashMap<(i64, i64, i64), usize, BuildHasherDefault<FxHasher>> =
        HashMap::with_capacity_and_hasher(points.len() / 2, Default::default());
    let mut sums: Vec<([f64; 3], u32)> = Vec::new();
    for p in points {
        let key = (
            (p.x * inv).floor() as i64,
            (p.y * inv).floor() as i64,
            (p.z * inv).floor() as i64,
        );
        let slot = *map.entry(key).or_insert_with(|| {
            sums.push(([0.0; 3], 0));
            sums.len() - 1
        });
        let s = &mut sums[slot];
        s.0[0] += p.x;
        s.0[1] += p.y;
        s.0[2] += p.z;
        s.1 += 1;
    }
    Ok(sums
        .into_iter()
        .map(|(s, n)| {
            let n = n as f64;
            Vec3::new(s[0] / n, s[1] / n, s[2] / n)
        })
        .collect())
}

/// Down-samples a 2.5D scan in its best-fit (PCA) plane: points are binned into square
/// columns of edge `cell` (m) in that plane, and each column becomes the centroid of its
/// points whose height lies within `depth_tolerance` (m) of the column's median height.
///
/// Unlike [`voxel_downsample`], a column spans the whole depth range, so depth noise is
/// averaged instead of quantised into voxel layers, and the median gate drops flying pixels.
/// Fails with [`GeometryError::Degenerate`] for coincident or collinear clouds.
pub fn column_downsample(points: &[Vec3], cell: f64, depth_tolerance: f64) -> Result<Vec<Vec3>> {
    validate_cloud(points)?;
    check_positive("voxel_size", cell)?;
    if depth_tolerance.is_nan() || depth_tolerance <= 0.0 {
        return Err(GeometryError::param(
            "depth_tolerance",
            depth_tolerance,
            "must be a number > 0 (infinity keeps every point)",
        ));
    }
    let plane = fit_plane(points, "down-sampling")?;
    let (ex, ey, n, c) = (plane.major, plane.minor, plane.normal, plane.centroid);
    let inv = 1.0 / cell;
    let mut map: HashMap<(i64, i64), u32, BuildHasherDefault<FxHasher>> =
        HashMap::with_capacity_and_hasher(points.len() / 2, Default::default());
    let mut bin_of = Vec::with_capacity(points.len());
    let mut heights = Vec::with_capacity(points.len());
    let mut counts: Vec<u32> = Vec::new();
    for p in points {
        let d = p.na() - c;
        let key = (
            (d.dot(&ex) * inv).floor() as i64,
            (d.dot(&ey) * inv).floor() as i64,
        );
        let bin = *map.entry(key).or_insert_with(|| {
            counts.push(0);
            (counts.len() - 1) as u32
        });
        counts[bin as usize] += 1;
        bin_of.push(bin);
        heights.push(d.dot(&n));
    }
    // Counting sort of point indices by bin.
    let mut start = Vec::with_capacity(counts.len() + 1);
    let mut acc = 0u32;
    start.push(0u32);
    for &k in &counts {
        acc += k;
        start.push(acc);
    }
    let mut fill = start.clone();
    let mut order = vec![0u32; points.len()];
    for (i, &b) in bin_of.iter().enumerate() {
        order[fill[b as usize] as usize] = i as u32;
        fill[b as usize] += 1;
    }
    let mut out = Vec::with_capacity(counts.len());
    let mut hs: Vec<f64> = Vec::new();
    for b in 0..counts.len() {
        let idx = &order[start[b] as usize..start[b + 1] as usize];
        hs.clear();
        hs.extend(idx.iter().map(|&i| heights[i as usize]));
        let mid = hs.len() / 2;
        let (_, median, _) = hs.select_nth_unstable_by(mid, f64::total_cmp);
        let median = *median;
        let mut sum = Vector3::zeros();
        let mut m = 0usize;
        for &i in idx {
            if (heights[i as usize] - median).abs() <= depth_tolerance {
                sum += points[i as usize].na();
                m += 1;
            }
        }
        if m > 0 {
            out.push(Vec3::from(sum / m as f64));
        }
    }
    Ok(out)
}

/// The k nearest neighbours of every point of a cloud (each point is its own first neighbour).
#[derive(Clone, Debug)]
pub struct KnnGraph {
    /// Neighbours per point (the point itself included).
    pub k: usize,
    /// `n · k` neighbour indices, nearest first, row per point.
    pub indices: Vec<u32>,
    /// `n · k` squared distances (m²) matching `indices`.
    pub dist2: Vec<f64>,
}

impl KnnGraph {
    /// Builds the graph with a 2D bucket grid over the cloud's best-fit plane (exact k
    /// nearest, ties broken by index; fast for surface scans), falling back to a k-d tree for
    /// clouds without a plane. `k` is capped at the number of points.
    pub fn build(points: &[Vec3], k: usize) -> Result<Self> {
        let k = check_knn_input(points, k)?;
        let Some(grid) = PlaneGrid::new(points, k) else {
            return Self::build_kdtree(points, k);
        };
        let mut indices = Vec::with_capacity(points.len() * k);
        let mut dist2 = Vec::with_capacity(points.len() * k);
        let mut cand: Vec<(f64, u32)> = Vec::new();
        for p in points {
            grid.knn(points, p, k, &mut cand);
            for &(d, i) in &cand {
                indices.push(i);
                dist2.push(d);
            }
        }
        Ok(KnnGraph { k, indices, dist2 })
    }

    /// Builds the graph with a k-d tree (`kiddo`); same result as [`KnnGraph::build`] up to
    /// the order of equidistant neighbours.
    pub fn build_kdtree(points: &[Vec3], k: usize) -> Result<Self> {
        let k = check_knn_input(points, k)?;
        let coords: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree: ImmutableKdTree<f64, 3> =
            ImmutableKdTree::new_from_slice(&coords).map_err(|e| GeometryError::Numerical {
                stage: "k-d tree construction",
                reason: format!("{e:?}"),
            })?;
        let kk = NonZeroUsize::new(k).unwrap_or(NonZeroUsize::MIN);
        let mut indices = Vec::with_capacity(points.len() * k);
        let mut dist2 = Vec::with_capacity(points.len() * k);
        for q in &coords {
            let res = tree
                .query(q)
                .nearest_n::<SquaredEuclidean<f64>>(kk)
                .execute();
            if res.len() < k {
                return Err(GeometryError::Numerical {
                    stage: "k-d tree query",
                    reason: format!("{} of {k} neighbours found", res.len()),
                });
            }
            for r in res.iter().take(k) {
                indices.push(r.item);
                dist2.push(r.distance);
            }
        }
        Ok(KnnGraph { k, indices, dist2 })
    }

    /// Number of points in the graph.
    pub fn len(&self) -> usize {
        self.indices.len().checked_div(self.k).unwrap_or(0)
    }

    /// True for a graph over no points.
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }

    /// The neighbour indices of point `i`, nearest first.
    pub fn neighbours(&self, i: usize) -> &[u32] {
        &self.indices[i * self.k..(i + 1) * self.k]
    }

    /// The squared neighbour distances (m²) of point `i`, nearest first.
    pub fn distances2(&self, i: usize) -> &[f64] {
        &self.dist2[i * self.k..(i + 1) * self.k]
    }
}

fn check_knn_input(points: &[Vec3], k: usize) -> Result<usize> {
    validate_cloud(points)?;
    if k == 0 {
        return Err(GeometryError::param("k", k, "must be at least 1"));
    }
    if points.len() > u32::MAX as usize {
        return Err(GeometryError::param(
            "points",
            points.len(),
            "at most 2^32 - 1 points",
        ));
    }
    Ok(k.min(points.len()))
}

/// Points bucketed in a dense 2D array of square cells over their best-fit plane, for exact
/// 3D k-nearest-neighbour queries on surface scans (in-plane distance bounds 3D distance).
struct PlaneGrid {
    origin: Vector3<f64>,
    ex: Vector3<f64>,
    ey: Vector3<f64>,
    cell: f64,
    nx: i64,
    ny: i64,
    /// Start of each cell's run in `order` (`nx · ny + 1` entries).
    start: Vec<u32>,
    order: Vec<u32>,
    /// Rings that usually hold k neighbours.
    first_ring: i64,
}

impl PlaneGrid {
    /// `None` when the cloud has no plane (coincident or collinear points).
    fn new(points: &[Vec3], k: usize) -> Option<Self> {
        let plane = fit_plane(points, "neighbour search").ok()?;
        let (ex, ey) = (plane.major, plane.minor);
        let uv: Vec<(f64, f64)> = points
            .iter()
            .map(|p| {
                let d = p.na() - plane.centroid;
                (d.dot(&ex), d.dot(&ey))
            })
            .collect();
        let (mut u0, mut u1, mut v0, mut v1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for &(u, v) in &uv {
            u0 = u0.min(u);
            u1 = u1.max(u);
            v0 = v0.min(v);
            v1 = v1.max(v);
        }
        let area = ((u1 - u0) * (v1 - v0)).max(1e-18);
        let spacing = (area / points.len() as f64).sqrt();
        // About one point per cell; never more cells than four per point.
        let mut cell = spacing.max(1e-9);
        while ((u1 - u0) / cell + 1.0) * ((v1 - v0) / cell + 1.0)
            > 4.0 * points.len() as f64 + 1024.0
        {
            cell *= 1.5;
        }
        let nx = ((u1 - u0) / cell).floor() as i64 + 1;
        let ny = ((v1 - v0) / cell).floor() as i64 + 1;
        let cell_of = |&(u, v): &(f64, f64)| {
            let i = (((u - u0) / cell).floor() as i64).clamp(0, nx - 1);
            let j = (((v - v0) / cell).floor() as i64).clamp(0, ny - 1);
            (j * nx + i) as usize
        };
        let ncell = (nx * ny) as usize;
        let mut start = vec![0u32; ncell + 1];
        let cells: Vec<usize> = uv.iter().map(cell_of).collect();
        for &c in &cells {
            start[c + 1] += 1;
        }
        for c in 0..ncell {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut order = vec![0u32; points.len()];
        for (i, &c) in cells.iter().enumerate() {
            order[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        let first_ring =
            ((k as f64 / std::f64::consts::PI).sqrt() * spacing / cell).ceil() as i64 + 1;
        Some(PlaneGrid {
            origin: plane.centroid + ex * u0 + ey * v0,
            ex,
            ey,
            cell,
            nx,
            ny,
            start,
            order,
            first_ring,
        })
    }

    /// The exact `k` nearest points to `q` as (squared distance, index), nearest first.
    fn knn(&self, points: &[Vec3], q: &Vec3, k: usize, out: &mut Vec<(f64, u32)>) {
        let d = q.na() - self.origin;
        let ci = ((d.dot(&self.ex) / self.cell).floor() as i64).clamp(0, self.nx - 1);
        let cj = ((d.dot(&self.ey) / self.cell).floor() as i64).clamp(0, self.ny - 1);
        let cmp = |a: &(f64, u32), b: &(f64, u32)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
        let mut ring = self.first_ring;
        loop {
            out.clear();
            let (i0, i1) = ((ci - ring).max(0), (ci + ring).min(self.nx - 1));
            let (j0, j1) = ((cj - ring).max(0), (cj + ring).min(self.ny - 1));
            let exhaustive = i0 == 0 && j0 == 0 && i1 == self.nx - 1 && j1 == self.ny - 1;
            for j in j0..=j1 {
                let row = (j * self.nx) as usize;
                let (a, b) = (
                    self.start[row + i0 as usize],
                    self.start[row + i1 as usize + 1],
                );
                for &i in &self.order[a as usize..b as usize] {
                    out.push(((points[i as usize].na() - q.na()).norm_squared(), i));
                }
            }
            // Points outside the window are at least `ring` cells away in the plane, so at
            // least that far in 3D.
            let safe = ring as f64 * self.cell;
            if out.len() >= k {
                out.select_nth_unstable_by(k - 1, cmp);
                out.truncate(k);
                let kth = out.iter().map(|x| x.0).fold(0.0, f64::max);
                if exhaustive || kth <= safe * safe {
                    out.sort_unstable_by(cmp);
                    return;
                }
            } else if exhaustive {
                out.sort_unstable_by(cmp);
                return;
            }
            ring *= 2;
        }
    }
}

/// Flags statistical outliers: a point is kept when its mean distance to its `k` nearest
/// neighbours is at most `mean + std_ratio · std` of that statistic over the cloud.
///
/// Uses the first `k` neighbours of `graph` (not counting the point itself). Returns the
/// inlier mask.
pub fn statistical_inliers(graph: &KnnGraph, k: usize, std_ratio: f64) -> Result<Vec<bool>> {
    if k == 0 {
        return Err(GeometryError::param("outlier_k", k, "must be at least 1"));
    }
    if !(std_ratio.is_finite() && std_ratio > 0.0) {
        return Err(GeometryError::param(
            "outlier_std_ratio",
            std_ratio,
            "must be a finite number > 0",
        ));
    }
    let n = graph.len();
    let k = k.min(graph.k.saturating_sub(1));
    if k == 0 || n < 3 {
        return Ok(vec![true; n]);
    }
    let mean_d: Vec<f64> = (0..n)
        .map(|i| {
            let d = &graph.distances2(i)[1..=k];
            d.iter().map(|d2| d2.sqrt()).sum::<f64>() / k as f64
        })
        .collect();
    let mu = mean_d.iter().sum::<f64>() / n as f64;
    let var = mean_d.iter().map(|d| (d - mu) * (d - mu)).sum::<f64>() / n as f64;
    let limit = mu + std_ratio * var.sqrt();
    Ok(mean_d.iter().map(|&d| d <= limit).collect())
}

/// Removes statistical outliers (see [`statistical_inliers`]) and returns the kept points.
pub fn remove_statistical_outliers(points: &[Vec3], k: usize, std_ratio: f64) -> Result<Vec<Vec3>> {
    let graph = KnnGraph::build(points, k + 1)?;
    let mask = statistical_inliers(&graph, k, std_ratio)?;
    Ok(points
        .iter()
        .zip(mask)
        .filter_map(|(p, keep)| keep.then_some(*p))
        .collect())
}

/// How to orient normals, whose sign PCA leaves open.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Orientation {
    /// Normals point toward this viewpoint (the camera centre, m).
    TowardPoint(Vec3),
    /// Normals have a positive component along this direction (e.g. up, `+z`).
    Along(Vec3),
}

impl Orientation {
    /// The reference direction at point `p`.
    fn reference(&self, p: &Vector3<f64>) -> Vector3<f64> {
        match self {
            Orientation::TowardPoint(c) => c.na() - p,
            Orientation::Along(d) => d.na(),
        }
    }

    /// Flips `n` so it agrees with the orientation at `p`.
    pub fn orient(&self, p: Vec3, n: Vec3) -> Vec3 {
        let n = n.na();
        if n.dot(&self.reference(&p.na())) < 0.0 {
            Vec3::from(-n)
        } else {
            Vec3::from(n)
        }
    }

    fn validate(&self) -> Result<()> {
        match self {
            Orientation::TowardPoint(c) if !c.is_finite() => Err(GeometryError::param(
                "viewpoint",
                format!("{c:?}"),
                "must be finite",
            )),
            Orientation::Along(d) if !(d.is_finite() && d.norm() > 0.0) => {
                Err(GeometryError::param(
                    "outward",
                    format!("{d:?}"),
                    "must be a finite non-zero vector",
                ))
            }
            _ => Ok(()),
        }
    }
}

/// A least-squares plane through a point set (principal component analysis).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlaneFit {
    /// Centroid of the points (m).
    pub centroid: Vector3<f64>,
    /// Unit normal (the direction of least variance).
    pub normal: Vector3<f64>,
    /// Unit direction of largest variance.
    pub major: Vector3<f64>,
    /// Unit direction of middle variance (`normal × major`, so the frame is right-handed).
    pub minor: Vector3<f64>,
    /// Standard deviations (m) along major, minor and normal.
    pub spread: Vector3<f64>,
}

/// Fits a plane by PCA; fails with [`GeometryError::Degenerate`] for coincident or collinear
/// points.
pub fn fit_plane(points: &[Vec3], stage: &'static str) -> Result<PlaneFit> {
    validate_cloud(points)?;
    if points.len() < 3 {
        return Err(GeometryError::TooFewPoints {
            stage,
            needed: 3,
            got: points.len(),
        });
    }
    let (centroid, cov) = covariance(points.iter().map(|p| p.na()));
    let (vals, vecs) = sorted_eigen(cov);
    let scale = vals[0].max(0.0).sqrt();
    if scale <= 1e-12 {
        return Err(GeometryError::Degenerate {
            stage,
            reason: "all points coincide".into(),
        });
    }
    if vals[1].max(0.0).sqrt() <= 1e-6 * scale {
        return Err(GeometryError::Degenerate {
            stage,
            reason: "the points are collinear".into(),
        });
    }
    let major = vecs[0];
    let normal = vecs[2];
    Ok(PlaneFit {
        centroid,
        normal,
        major,
        minor: normal.cross(&major).normalize(),
        spread: Vector3::new(
            vals[0].max(0.0).sqrt(),
            vals[1].max(0.0).sqrt(),
            vals[2].max(0.0).sqrt(),
        ),
    })
}

fn covariance(points: impl Iterator<Item = Vector3<f64>> + Clone) -> (Vector3<f64>, Matrix3<f64>) {
    let mut n = 0usize;
    let mut c = Vector3::zeros();
    for p in points.clone() {
        c += p;
        n += 1;
    }
    let c = c / n.max(1) as f64;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - c;
        cov += d * d.transpose();
    }
    (c, cov / n.max(1) as f64)
}

/// Eigen-decomposition of a symmetric 3×3 matrix, eigenvalues descending.
fn sorted_eigen(m: Matrix3<f64>) -> ([f64; 3], [Vector3<f64>; 3]) {
    let e = SymmetricEigen::new(m);
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| e.eigenvalues[b].total_cmp(&e.eigenvalues[a]));
    let vals = idx.map(|i| e.eigenvalues[i]);
    let vecs = idx.map(|i| e.eigenvectors.column(i).into_owned());
    (vals, vecs)
}

/// Unit normals by local PCA over each point's `k` nearest neighbours, oriented by `orientation`.
pub fn estimate_normals(points: &[Vec3], k: usize, orientation: Orientation) -> Result<Vec<Vec3>> {
    orientation.validate()?;
    if k < 3 {
        return Err(GeometryError::param("normal_k", k, "must be at least 3"));
    }
    let graph = KnnGraph::build(points, k)?;
    Ok((0..points.len())
        .map(|i| {
            let nb = graph.neighbours(i);
            let (_, cov) = covariance(nb.iter().map(|&j| points[j as usize].na()));
            let (_, vecs) = sorted_eigen(cov);
            orientation.orient(points[i], Vec3::from(vecs[2]))
        })
        .collect())
}

/// A point moved onto its local quadratic surface fit, with that fit's analytic normal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// The point projected onto the fitted surface along the local PCA normal (m).
    pub point: Vec3,
    /// Unit outward normal of the fitted surface at `point`.
    pub normal: Vec3,
}

/// Fits, at every kept point, a weighted (taper `(1 − d²/2d²_max)²`) quadratic height field `h(a, b)` over its neighbours
/// in the local PCA frame, rejects neighbours with residual over 3 RMS and refits once, then
/// returns the point projected onto the fit and the fit's analytic normal.
///
/// `graph` must be built over `points`; `mask` (if given) excludes neighbours flagged false.
/// Points with fewer than 10 usable neighbours fall back to the PCA plane.
pub fn fit_local_surfaces(
    points: &[Vec3],
    graph: &KnnGraph,
    mask: Option<&[bool]>,
    k: usize,
    orientation: Orientation,
) -> Result<Vec<SurfacePoint>> {
    orientation.validate()?;
    if k < 3 {
        return Err(GeometryError::param("normal_k", k, "must be at least 3"));
    }
    if graph.len() != points.len() || mask.is_some_and(|m| m.len() != points.len()) {
        return Err(GeometryError::LengthMismatch(
            "neighbour graph, mask and points must have the same length".into(),
        ));
    }
    let mut out = Vec::with_capacity(points.len());
    let mut local: Vec<(Vector3<f64>, f64)> = Vec::with_capacity(graph.k);
    let mut coords: Vec<[f64; 4]> = Vec::with_capacity(graph.k);
    for i in 0..points.len() {
        if mask.is_some_and(|m| !m[i]) {
            continue;
        }
        local.clear();
        for (&j, &d2) in graph.neighbours(i).iter().zip(graph.distances2(i)) {
            if mask.is_none_or(|m| m[j as usize]) {
                local.push((points[j as usize].na(), d2));
                if local.len() == k {
                    break;
                }
            }
        }
        out.push(fit_one(points[i].na(), &local, &mut coords, &orientation));
    }
    Ok(out)
}

/// Local fit at one point; `nb` holds (neighbour, squared distance).
fn fit_one(
    p: Vector3<f64>,
    nb: &[(Vector3<f64>, f64)],
    coords: &mut Vec<[f64; 4]>,
    orientation: &Orientation,
) -> SurfacePoint {
    let fallback_normal = orientation.reference(&p).normalize();
    if nb.len() < 3 {
        return SurfacePoint {
            point: Vec3::from(p),
            normal: Vec3::from(fallback_normal),
        };
    }
    let (c, cov) = covariance(nb.iter().map(|(q, _)| *q));
    let (vals, vecs) = sorted_eigen(cov);
    if vals[1] <= 1e-12 * vals[0].max(1e-300) {
        return SurfacePoint {
            point: Vec3::from(p),
            normal: Vec3::from(fallback_normal),
        };
    }
    let mut n = vecs[2];
    if n.dot(&orientation.reference(&p)) < 0.0 {
        n = -n;
    }
    let t1 = vecs[0];
    let t2 = n.cross(&t1);
    // Plane fallback: project onto the PCA plane.
    let plane = SurfacePoint {
        point: Vec3::from(p - n * (p - c).dot(&n)),
        normal: Vec3::from(n),
    };
    if nb.len() < 10 {
        return plane;
    }
    let h2 = nb.iter().map(|(_, d2)| *d2).fold(0.0, f64::max).max(1e-300);
    coords.clear();
    for (q, d2) in nb {
        let d = q - p;
        // Smooth biweight-like taper, 1 at the point and 1/4 at the farthest neighbour.
        let t = 1.0 - 0.5 * d2 / h2;
        coords.push([d.dot(&t1), d.dot(&t2), d.dot(&n), t * t]);
    }
    let mut keep_limit = f64::INFINITY;
    let mut coef = None;
    for _pass in 0..2 {
        let mut ata = Matrix6::<f64>::zeros();
        let mut atb = Vector6::<f64>::zeros();
        let mut count = 0;
        for c in coords.iter() {
            let [a, b, h, w] = *c;
            let row = Vector6::new(1.0, a, b, a * a, a * b, b * b);
            if let Some(prev) = &coef {
                let r: f64 = (row.dot(prev) - h).abs();
                if r > keep_limit {
                    continue;
                }
            }
            count += 1;
            // Upper triangle only; mirrored below.
            for r in 0..6 {
                for s in r..6 {
                    ata[(r, s)] += w * row[r] * row[s];
                }
                atb[r] += w * row[r] * h;
            }
        }
        if count < 8 {
            break;
        }
        for r in 0..6 {
            for s in 0..r {
                ata[(r, s)] = ata[(s, r)];
            }
        }
        let Some(chol) = ata.cholesky() else {
            break;
        };
        let x = chol.solve(&atb);
        if !x.iter().all(|v| v.is_finite()) {
            break;
        }
        // Residual RMS for the rejection pass.
        let mut sr = 0.0;
        let mut sw = 0.0;
        for c in coords.iter() {
            let [a, b, h, w] = *c;
            let row = Vector6::new(1.0, a, b, a * a, a * b, b * b);
            let r = row.dot(&x) - h;
            sr += w * r * r;
            sw += w;
        }
        let rms = (sr / sw.max(1e-300)).sqrt();
        coef = Some(x);
        if rms <= 0.0 {
            break;
        }
        keep_limit = 3.0 * rms;
    }
    let Some(x) = coef else {
        return plane;
    };
    // Height and gradient at the query's own tangent position (a = b = 0).
    let (h0, ga, gb) = (x[0], x[1], x[2]);
    let normal = (n - t1 * ga - t2 * gb).normalize();
    SurfacePoint {
        point: Vec3::from(p + n * h0),
        normal: Vec3::from(normal),
    }
}
