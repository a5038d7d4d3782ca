//! Seeded, area-weighted uniform sampling of points on triangle meshes.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use seebelow_sdk::{Mesh, Vec3};

use crate::error::{GeometryError, Result};
use crate::mesh::{triangle_area, validate_mesh};

/// Draws `n` points uniformly (by area) from the mesh surface, reproducibly from `seed`.
///
/// Fails with [`GeometryError::InvalidMesh`] for a mesh with no area.
pub fn sample_surface(mesh: &Mesh, n: usize, seed: u64) -> Result<Vec<Vec3>> {
    validate_mesh(mesh)?;
    let mut cumulative = Vec::with_capacity(mesh.triangles.len());
    let mut total = 0.0;
    for t in &mesh.triangles {
        total += triangle_area(&mesh.vertices, t);
        cumulative.push(total);
    }
    if !(total > 0.0 && total.is_finite()) {
        return Err(GeometryError::InvalidMesh(
            "the mesh has no surface area to sample".into(),
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let target = rng.random::<f64>() * total;
        let ti = cumulative
            .partition_point(|&c| c <= target)
            .min(cumulative.len() - 1);
        let [a, b, c] = mesh.triangles[ti].map(|i| mesh.vertices[i as usize].na());
        // Uniform barycentric sampling (square-root trick).
        let r1: f64 = rng.random::<f64>().sqrt();
        let r2: f64 = rng.random();
        let p = a * (1.0 - r1) + b * (r1 * (1.0 - r2)) + c * (r1 * r2);
        out.push(Vec3::from(p));
    }
    Ok(out)
}
