//! Random phantoms: one tumor (shape, size, position, yaw) and the tissue layers
//! (thicknesses, moduli), drawn from a seed within the `[randomise]` ranges, as the `[world]`
//! keys of the simulator (`docs/simulator.md`).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use toml::{Table, Value};

use crate::config::{RandomiseSection, Range};

/// One drawn phantom, as `[world]` overrides.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PhantomSpec {
    /// A short human-readable description (shape and main sizes in mm).
    pub label: String,
    /// The `[[world.tumors]]` entry.
    pub tumor: Table,
    /// `[world.layers]` keys to set (m).
    pub layers: Table,
    /// `[world.tissue]` keys to set (Pa).
    pub tissue: Table,
}

fn uniform(rng: &mut ChaCha8Rng, r: Range) -> f64 {
    r[0] + (r[1] - r[0]) * rng.random::<f64>()
}

fn floats(v: &[f64]) -> Value {
    Value::Array(v.iter().map(|x| Value::Float(*x)).collect())
}

/// Draws a phantom from `seed`.
pub fn draw(r: &RandomiseSection, seed: u64) -> PhantomSpec {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let skin = uniform(&mut rng, r.skin_m);
    let fat = uniform(&mut rng, r.fat_m);
    let muscle = uniform(&mut rng, r.muscle_m);
    let moduli = [
        uniform(&mut rng, r.skin_modulus_pa),
        uniform(&mut rng, r.fat_modulus_pa),
        uniform(&mut rng, r.muscle_modulus_pa),
    ];
    let max_h = (fat - r.min_cover_m).max(0.001);
    let shape = r.shapes[rng.random_range(0..r.shapes.len())].clone();
    let x = uniform(&mut rng, [-r.position_m, r.position_m]);
    let y = uniform(&mut rng, [-r.position_m, r.position_m]);
    let yaw = uniform(&mut rng, r.yaw_rad);
    let mut t = Table::new();
    t.insert("shape".into(), Value::String(shape.clone()));
    t.insert("position".into(), floats(&[x, y]));
    t.insert("yaw".into(), Value::Float(yaw));
    let label = match shape.as_str() {
        "hemisphere" => {
            let rad = uniform(&mut rng, r.hemisphere_radius_m).min(max_h);
            t.insert("radius".into(), Value::Float(rad));
            format!("hemisphere r {:.1}", rad * 1e3)
        }
        "ellipsoid" => {
            let a = uniform(&mut rng, r.ellipsoid_a_m);
            let b = uniform(&mut rng, r.ellipsoid_b_m);
            let c = uniform(&mut rng, r.ellipsoid_c_m).min(max_h);
            t.insert("semi_axes".into(), floats(&[a, b, c]));
            format!("ellipsoid {:.1}×{:.1}×{:.1}", a * 1e3, b * 1e3, c * 1e3)
        }
        "crescent" => {
            let rad = uniform(&mut rng, r.crescent_radius_m);
            let cut = rad * uniform(&mut rng, r.crescent_cut_fraction);
            // The cut must reach out of the disk (a crescent, not a ring) and overlap it.
            let off = (rad * uniform(&mut rng, r.crescent_offset_fraction))
                .max(rad - cut + 1e-4)
                .min(rad + cut - 1e-4);
            let h = uniform(&mut rng, r.crescent_height_m).min(max_h);
            let fillet = (0.002f64).min(h);
            t.insert("radius".into(), Value::Float(rad));
            t.insert("cut_radius".into(), Value::Float(cut));
            t.insert("cut_offset".into(), Value::Float(off));
            t.insert("height".into(), Value::Float(h));
            t.insert("fillet".into(), Value::Float(fillet));
            format!("crescent r {:.1} h {:.1}", rad * 1e3, h * 1e3)
        }
        _ => {
            let rad = uniform(&mut rng, r.blob_radius_m);
            let h = uniform(&mut rng, r.blob_height_m).min(max_h);
            let mut lobes = [0.0; 3];
            for l in &mut lobes {
                *l = uniform(&mut rng, [0.0, r.blob_lobe_max]);
            }
            let sum: f64 = lobes.iter().sum();
            if sum > 0.5 {
                lobes.iter_mut().for_each(|l| *l *= 0.5 / sum);
            }
            let phases = [
                uniform(&mut rng, [0.0, std::f64::consts::TAU]),
                uniform(&mut rng, [0.0, std::f64::consts::TAU]),
                uniform(&mut rng, [0.0, std::f64::consts::TAU]),
            ];
            t.insert("radius".into(), Value::Float(rad));
            t.insert("height".into(), Value::Float(h));
            t.insert("lobes".into(), floats(&lobes));
            t.insert("lobe_phases".into(), floats(&phases));
            format!("blob r0 {:.1} h {:.1}", rad * 1e3, h * 1e3)
        }
    };
    let mut layers = Table::new();
    layers.insert("skin".into(), Value::Float(skin));
    layers.insert("fat".into(), Value::Float(fat));
    layers.insert("muscle".into(), Value::Float(muscle));
    let mut tissue = Table::new();
    tissue.insert("skin_modulus".into(), Value::Float(moduli[0]));
    tissue.insert("fat_modulus".into(), Value::Float(moduli[1]));
    tissue.insert("muscle_modulus".into(), Value::Float(moduli[2]));
    PhantomSpec {
        label: format!(
            "{label} at ({:.1}, {:.1}) mm, fat {:.1} mm",
            x * 1e3,
            y * 1e3,
            fat * 1e3
        ),
        tumor: t,
        layers,
        tissue,
    }
}

impl PhantomSpec {
    /// Applies the phantom to a `[world]` table: the tumor list is replaced, the layer and
    /// tissue keys are set.
    pub fn apply(&self, world: &mut Table) {
        world.insert(
            "tumors".into(),
            Value::Array(vec![Value::Table(self.tumor.clone())]),
        );
        for (name, keys) in [("layers", &self.layers), ("tissue", &self.tissue)] {
            let entry = world
                .entry(name.to_string())
                .or_insert_with(|| Value::Table(Table::new()));
            if !entry.is_table() {
                *entry = Value::Table(Table::new());
            }
            if let Some(t) = entry.as_table_mut() {
                for (k, v) in keys {
                    t.insert(k.clone(), v.clone());
                }
            }
        }
    }
}
