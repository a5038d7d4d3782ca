//! Evaluation of a reconstructed tumor surface against the ground truth: F-score at a radius,
//! Chamfer distance and centroid error, under two protocols.
//!
//! Both surfaces become point sets first: a mesh with surface area is sampled uniformly by
//! area ([`crate::sample::sample_surface`], `samples` points, seeded), a mesh without
//! triangles (or with zero area) is taken as its vertices, and a point set as given. With
//! `A` the reconstructed points, `B` the ground-truth points and `d(p, S) = min_{s∈S} |p − s|`
//! (nearest neighbour by a k-d tree):
//!
//! * precision `P = |{a ∈ A : d(a, B) ≤ r}| / |A|`,
//! * recall `R = |{b ∈ B : d(b, A) ≤ r}| / |B|`,
//! * F-score `F = 2PR / (P + R)` (0 when `P + R = 0`),
//! * Chamfer distance `CD = ½ (mean_{a∈A} d(a, B) + mean_{b∈B} d(b, A))` (m, not squared),
//! * centroid error `|mean(A) − mean(B)|` (m).
//!
//! Protocols (both always computed, see [`Evaluation`]):
//! * **world frame**: the point sets as they are, so localisation errors count;
//! * **centred**: each set moved to its own centroid first (the protocol of the SeeBelow
//!   paper's evaluation): shape only; its centroid error is 0 by construction.
//!
//! Beside these sampled point-to-point scores, [`Evaluation::exact`] scores each sampled point
//! by its exact distance to the other side's *mesh* (`d(a, M_B)`, parry's `TriMesh`
//! projection), when both sides are meshes with triangles: the same formulas with `B`, `A`
//! replaced by the surfaces, free of the sampling density's bias on the nearest-neighbour
//! distance.
//!
//! All lengths are in metres.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Vector3;
use seebelow_sdk::{Mesh, Vec3};
use serde::{Deserialize, Serialize};

use crate::error::{GeometryError, Result};
use crate::mesh::{triangle_area, validate_mesh};
use crate::sample::sample_surface;

/// Default F-score radius (m): 3 mm.
pub const DEFAULT_RADIUS_M: f64 = 0.003;
/// Default number of points sampled from each mesh surface.
pub const DEFAULT_SAMPLES: usize = 10_000;

/// Stream constant mixed into the seed for the ground-truth samples, so the two surfaces never
/// share a sample pattern.
const GROUND_TRUTH_STREAM: u64 = 0x9E37_79B9_7F4A_7C15;

/// Parameters of an evaluation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalParams {
    /// F-score radius `r` (m, > 0; default 0.003).
    pub radius_m: f64,
    /// Points sampled from each mesh surface (≥ 1; default 10 000).
    pub samples: usize,
    /// Seed of the surface sampling (default 0).
    pub seed: u64,
}

impl Default for EvalParams {
    fn default() -> Self {
        Self {
            radius_m: DEFAULT_RADIUS_M,
            samples: DEFAULT_SAMPLES,
            seed: 0,
        }
    }
}

impl EvalParams {
    /// Checks the radius and the sample count.
    pub fn validate(&self) -> Result<()> {
        if !(self.radius_m.is_finite() && self.radius_m > 0.0) {
            return Err(GeometryError::param(
                "radius_m",
                self.radius_m,
                "must be a finite distance > 0",
            ));
        }
        if self.samples == 0 {
            return Err(GeometryError::param("samples", 0, "must be at least 1"));
        }
        Ok(())
    }
}

/// A non-finite number as JSON `null` (which is what serde_json writes for it), and back as NaN.
pub use seebelow_records::eval::{Evaluation, ExactScores, PointSource, Scores};

/// A surface to evaluate: a mesh (sampled by area) or a point set (used as given).
#[derive(Clone, Copy, Debug)]
pub enum SurfaceInput<'a> {
    /// A triangle mesh; one with no triangles or no area counts as its vertices.
    Mesh(&'a Mesh),
    /// A point set (m).
    Points(&'a [Vec3]),
}

/// A mesh as parry's `TriMesh` (`None` without triangles, or when parry refuses it).
fn parry_mesh(m: &Mesh) -> Option<parry3d_f64::shape::TriMesh> {
    if m.triangles.is_empty() {
        return None;
    }
    let vertices = m
        .vertices
        .iter()
        .map(|v| nalgebra::Point3::new(v.x, v.y, v.z))
        .collect();
    parry3d_f64::shape::TriMesh::new(vertices, m.triangles.clone()).ok()
}

/// Distances from `points` to the surface `mesh` (unsigned: to the nearest point of a face).
fn distances_to_mesh(points: &[Vec3], mesh: &parry3d_f64::shape::TriMesh) -> Vec<f64> {
    use parry3d_f64::query::PointQuery;
    points
        .iter()
        .map(|p| mesh.distance_to_local_point(&nalgebra::Point3::new(p.x, p.y, p.z), false))
        .collect()
}

/// The exact scores of sampled points `a` (on `recon`) and `b` (on `truth`) at radius `r`.
pub fn exact_scores(
    a: &[Vec3],
    recon: &Mesh,
    b: &[Vec3],
    truth: &Mesh,
    radius_m: f64,
) -> Option<ExactScores> {
    let (mr, mt) = (parry_mesh(recon)?, parry_mesh(truth)?);
    if a.is_empty() || b.is_empty() {
        return None;
    }
    let a_to_truth = distances_to_mesh(a, &mt);
    let b_to_recon = distances_to_mesh(b, &mr);
    let share = |d: &[f64]| d.iter().filter(|&&x| x <= radius_m).count() as f64 / d.len() as f64;
    let mean = |d: &[f64]| d.iter().sum::<f64>() / d.len() as f64;
    let (precision, recall) = (share(&a_to_truth), share(&b_to_recon));
    Some(ExactScores {
        precision,
        recall,
        fscore: if precision + recall > 0.0 {
            2.0 * precision * recall / (precision + recall)
        } else {
            0.0
        },
        chamfer_m: 0.5 * (mean(&a_to_truth) + mean(&b_to_recon)),
    })
}

/// The points a surface is scored by (see the module docs), and where they came from.
pub fn surface_points(
    surface: SurfaceInput<'_>,
    samples: usize,
    seed: u64,
) -> Result<(Vec<Vec3>, PointSource)> {
    let (points, source) = match surface {
        SurfaceInput::Points(p) => (p.to_vec(), PointSource::Points),
        SurfaceInput::Mesh(m) => {
            validate_mesh(m)?;
            let area: f64 = m
                .triangles
                .iter()
                .map(|t| triangle_area(&m.vertices, t))
                .sum();
            if area > 0.0 && area.is_finite() {
                (sample_surface(m, samples, seed)?, PointSource::SampledMesh)
            } else {
                (m.vertices.clone(), PointSource::MeshVertices)
            }
        }
    };
    check_points(&points)?;
    Ok((points, source))
}

fn check_points(points: &[Vec3]) -> Result<()> {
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

/// The mean of a non-empty point set (m).
pub fn centroid(points: &[Vec3]) -> Result<Vec3> {
    check_points(points)?;
    let sum: Vector3<f64> = points.iter().map(|p| p.na()).sum();
    Ok(Vec3::from(sum / points.len() as f64))
}

/// The point set moved so that its centroid is the origin.
pub fn centred(points: &[Vec3]) -> Result<Vec<Vec3>> {
    let c = centroid(points)?.na();
    Ok(points.iter().map(|p| Vec3::from(p.na() - c)).collect())
}

/// For every point of `from`, the distance (m) to its nearest point of `to` (k-d tree).
pub fn nearest_distances(from: &[Vec3], to: &[Vec3]) -> Result<Vec<f64>> {
    check_points(from)?;
    check_points(to)?;
    let coords: Vec<[f64; 3]> = to.iter().map(|p| [p.x, p.y, p.z]).collect();
    let tree: ImmutableKdTree<f64, 3> =
        ImmutableKdTree::new_from_slice(&coords).map_err(|e| GeometryError::Numerical {
            stage: "k-d tree construction",
            reason: format!("{e:?}"),
        })?;
    Ok(from
        .iter()
        .map(|p| {
            tree.query(&[p.x, p.y, p.z])
                .nearest_one::<SquaredEuclidean<f64>>()
                .execute()
                .distance
                .max(0.0)
                .sqrt()
        })
        .collect())
}

/// Scores one protocol on two point sets as they are: `reconstruction` (A) against
/// `ground_truth` (B) at radius `radius_m` (see the module docs for the formulas).
pub fn score_points(
    reconstruction: &[Vec3],
    ground_truth: &[Vec3],
    radius_m: f64,
) -> Result<Scores> {
    if !(radius_m.is_finite() && radius_m > 0.0) {
        return Err(GeometryError::param(
            "radius_m",
            radius_m,
            "must be a finite distance > 0",
        ));
    }
    let a_to_b = nearest_distances(reconstruction, ground_truth)?;
    let b_to_a = nearest_distances(ground_truth, reconstruction)?;
    let share = |d: &[f64]| d.iter().filter(|&&x| x <= radius_m).count() as f64 / d.len() as f64;
    let mean = |d: &[f64]| d.iter().sum::<f64>() / d.len() as f64;
    let precision = share(&a_to_b);
    let recall = share(&b_to_a);
    let fscore = if precision + recall > 0.0 {
        2.0 * precision * recall / (precision + recall)
    } else {
        0.0
    };
    let centroid_error_m = (centroid(reconstruction)?.na() - centroid(ground_truth)?.na()).norm();
    Ok(Scores {
        precision,
        recall,
        fscore,
        chamfer_m: 0.5 * (mean(&a_to_b) + mean(&b_to_a)),
        centroid_error_m,
    })
}

/// Evaluates a reconstruction against the ground truth under both protocols.
///
/// The reconstruction is sampled with `params.seed`, the ground truth with a seed derived
/// from it on another stream. Fails with [`GeometryError::EmptyCloud`] when either side has
/// no points (a caller that counts an empty reconstruction as a failed trial scores it F = 0).
pub fn evaluate_surfaces(
    reconstruction: SurfaceInput<'_>,
    ground_truth: SurfaceInput<'_>,
    params: &EvalParams,
) -> Result<Evaluation> {
    params.validate()?;
    let (a, a_src) = surface_points(reconstruction, params.samples, params.seed)?;
    let (b, b_src) = surface_points(
        ground_truth,
        params.samples,
        params.seed ^ GROUND_TRUTH_STREAM,
    )?;
    let world = score_points(&a, &b, params.radius_m)?;
    let centred = score_points(&centred(&a)?, &centred(&b)?, params.radius_m)?;
    let exact = match (reconstruction, ground_truth) {
        (SurfaceInput::Mesh(r), SurfaceInput::Mesh(t)) => {
            exact_scores(&a, r, &b, t, params.radius_m)
        }
        _ => None,
    };
    Ok(Evaluation {
        radius_m: params.radius_m,
        samples: params.samples,
        reconstruction_points: a.len(),
        ground_truth_points: b.len(),
        reconstruction_source: a_src,
        ground_truth_source: b_src,
        world,
        // Exactly 0 rather than a rounding residue of the two centrings.
        centred: Scores {
            centroid_error_m: 0.0,
            ..centred
        },
        exact,
    })
}

/// Evaluates a reconstructed mesh against a ground-truth mesh under both protocols (a mesh
/// with no triangles is scored by its vertices).
pub fn evaluate(
    reconstruction: &Mesh,
    ground_truth: &Mesh,
    params: &EvalParams,
) -> Result<Evaluation> {
    evaluate_surfaces(
        SurfaceInput::Mesh(reconstruction),
        SurfaceInput::Mesh(ground_truth),
        params,
    )
}
