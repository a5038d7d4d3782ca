//! The scores of a reconstruction against the ground truth, as `summary.json` records them
//! (computed by `seebelow_geometry::eval`).

use serde::{Deserialize, Serialize};

/// NaN as JSON `null` (and back).
mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        match v.is_finite() {
            true => s.serialize_f64(*v),
            false => s.serialize_none(),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// How a surface was turned into points.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum PointSource {
    /// Sampled uniformly by area from a mesh.
    SampledMesh,
    /// A mesh's vertices (it had no triangles or no area).
    MeshVertices,
    /// A point set used as given.
    Points,
}

/// The scores of one protocol.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Scores {
    /// Share of reconstructed points within `r` of the ground truth, in [0, 1].
    pub precision: f64,
    /// Share of ground-truth points within `r` of the reconstruction, in [0, 1].
    pub recall: f64,
    /// Harmonic mean of precision and recall (0 when both are 0).
    pub fscore: f64,
    /// Symmetric Chamfer distance: mean of the two directed mean nearest-neighbour distances (m);
    /// NaN (`null` in JSON) when a side has no points.
    #[serde(with = "nan_as_null")]
    #[schemars(with = "Option<f64>")]
    pub chamfer_m: f64,
    /// Distance between the centroids of the two point sets (m); NaN (`null`) as above.
    #[serde(with = "nan_as_null")]
    #[schemars(with = "Option<f64>")]
    pub centroid_error_m: f64,
}

/// An evaluation under both protocols.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Evaluation {
    /// F-score radius `r` (m).
    pub radius_m: f64,
    /// Points sampled per mesh surface (the requested count).
    pub samples: usize,
    /// Points actually scored on the reconstruction side.
    pub reconstruction_points: usize,
    /// Points actually scored on the ground-truth side.
    pub ground_truth_points: usize,
    /// How the reconstruction became points.
    pub reconstruction_source: PointSource,
    /// How the ground truth became points.
    pub ground_truth_source: PointSource,
    /// Scores in the world (base) frame: localisation errors count.
    pub world: Scores,
    /// Scores after moving each point set to its own centroid (the paper's protocol).
    pub centred: Scores,
    /// World-frame scores by exact point-to-mesh distances; `null` unless both sides are
    /// meshes with triangles.
    pub exact: Option<ExactScores>,
}

/// World-frame scores by exact point-to-surface distances (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ExactScores {
    /// Share of reconstructed points within `r` of the ground-truth surface, in [0, 1].
    pub precision: f64,
    /// Share of ground-truth points within `r` of the reconstructed surface, in [0, 1].
    pub recall: f64,
    /// Harmonic mean of precision and recall (0 when both are 0).
    pub fscore: f64,
    /// Mean of the two directed mean point-to-surface distances (m).
    pub chamfer_m: f64,
}
