//! Cost of one simulated second of the 1 kHz loop in contact: 1000 × (robot step + load-cell read).

use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{UnitQuaternion, Vector3};
use seebelow_plugin_sim::{
    LoadCellConfig, RobotConfig, SimLoadCell, SimRobot, SimWorld, WorldConfig,
};
use seebelow_sdk::{Context, ForceSensor, Plugin, Robot, RobotCommand, SceneSource, Vec3};

fn loop_in_contact(c: &mut Criterion) {
    loop_in_contact_for(c, "sim_1s_loop_1khz_in_contact", WorldConfig::default());
    let mut cfg = WorldConfig::default();
    cfg.tissue.model = seebelow_plugin_sim::config::TissueModel::Continuum;
    loop_in_contact_for(c, "sim_1s_loop_1khz_in_contact_continuum", cfg);
}

fn loop_in_contact_for(c: &mut Criterion, name: &str, cfg: WorldConfig) {
    let world = Arc::new(SimWorld::new(cfg, &Context::new(1, 0)).unwrap());
    let ctx = Context::new(1, 0).with_world(world.clone());
    let cfg = RobotConfig {
        damping: 150.0,
        ..RobotConfig::default()
    };
    let mut robot = SimRobot::new(cfg, &ctx).unwrap();
    let mut cell = SimLoadCell::new(LoadCellConfig::default(), &ctx).unwrap();
    let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let apex = world.phantom().tumor_top(0).unwrap();
    // On the tumor's flank, pressing 6 N with a small sideways push (sliding contact).
    world
        .set_tip(
            Vector3::new(apex.x + 0.004, apex.y, world.phantom().tip_radius()),
            down,
        )
        .unwrap();
    robot
        .command(&RobotCommand::wrench(
            Vec3::new(0.3, 0.0, -6.0),
            down.into(),
        ))
        .unwrap();
    for i in 0..500 {
        robot.step(1e-3).unwrap();
        cell.read(i as f64 * 1e-3).unwrap();
    }
    assert!(world.snapshot().unwrap().contact.column_force > 1.0);
    c.bench_function(name, |b| {
        b.iter(|| {
            // Reset to keep the tip in contact over every iteration.
            world
                .set_tip(Vector3::new(apex.x + 0.004, apex.y, apex.z + 0.0055), down)
                .unwrap();
            let mut t = world.snapshot().unwrap().t;
            for _ in 0..1000 {
                let s = robot.step(1e-3).unwrap();
                t = s.t;
                std::hint::black_box(cell.read(t).unwrap());
            }
            std::hint::black_box(t)
        })
    });
}

/// One contact evaluation on the tumor's flank at 6 mm indentation, per tissue model.
fn contact_evaluation(c: &mut Criterion) {
    use seebelow_plugin_sim::config::TissueModel;
    for (name, model) in [
        ("contact_column", TissueModel::Column),
        ("contact_continuum", TissueModel::Continuum),
    ] {
        let mut cfg = WorldConfig::default();
        cfg.tissue.model = model;
        let world = SimWorld::new(cfg, &Context::new(1, 0)).unwrap();
        let p = world.phantom();
        let apex = p.tumor_top(0).unwrap();
        let (s, _) = p.surface_at(apex.x + 0.004, apex.y).unwrap();
        let pos = Vector3::new(apex.x + 0.004, apex.y, s.z + p.tip_radius() - 0.006);
        let v = Vector3::new(0.002, 0.0, -0.001);
        let prev = p.contact(&pos, &v, 0.0);
        c.bench_function(name, |b| {
            b.iter(|| {
                std::hint::black_box(p.contact_step(std::hint::black_box(&pos), &v, &prev, 1e-4))
            })
        });
    }
}

/// The process's user + system CPU time (s), from `/proc/self/stat` (Linux; 100 Hz ticks).
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// Building the continuum world (its effective-thickness field) for one tumor of each kind.
fn continuum_world_build(c: &mut Criterion) {
    use seebelow_plugin_sim::config::{TissueModel, TumorConfig, TumorShape};
    let mut g = c.benchmark_group("continuum_world_build");
    g.sample_size(10);
    let mesh = format!(
        "{}/../../configs/meshes/peanut.ply",
        env!("CARGO_MANIFEST_DIR")
    );
    g.bench_function("column_hemisphere", |b| {
        b.iter(|| {
            std::hint::black_box(
                SimWorld::new(WorldConfig::default(), &Context::new(1, 0)).unwrap(),
            )
        })
    });
    for (name, tumor) in [
        ("hemisphere", TumorConfig::default()),
        (
            "crescent",
            TumorConfig {
                shape: TumorShape::Crescent,
                ..TumorConfig::default()
            },
        ),
        (
            "mesh_peanut",
            TumorConfig {
                shape: TumorShape::Mesh,
                path: mesh,
                scale: 0.001,
                ..TumorConfig::default()
            },
        ),
    ] {
        let mut cfg = WorldConfig::default();
        cfg.tissue.model = TissueModel::Continuum;
        cfg.tumors = vec![tumor];
        // CPU time of one build (all threads; wall time on a shared machine says little).
        if let Some(t0) = cpu_seconds() {
            let wall = std::time::Instant::now();
            std::hint::black_box(SimWorld::new(cfg.clone(), &Context::new(1, 0)).unwrap());
            if let Some(t1) = cpu_seconds() {
                eprintln!(
                    "continuum_world_build/{name}: {:.2} s CPU, {:.2} s wall",
                    t1 - t0,
                    wall.elapsed().as_secs_f64()
                );
            }
        }
        g.bench_function(name, |b| {
            b.iter(|| {
                std::hint::black_box(SimWorld::new(cfg.clone(), &Context::new(1, 0)).unwrap())
            })
        });
    }
    g.finish();
}

fn camera_capture(c: &mut Criterion) {
    let world = Arc::new(SimWorld::new(WorldConfig::default(), &Context::new(1, 0)).unwrap());
    let ctx = Context::new(1, 0).with_world(world);
    let mut cam = seebelow_plugin_sim::SimCamera::new(Default::default(), &ctx).unwrap();
    c.bench_function("camera_capture_848x480_stride2", |b| {
        b.iter(|| std::hint::black_box(cam.capture().unwrap().len()))
    });
}

criterion_group!(
    benches,
    loop_in_contact,
    contact_evaluation,
    continuum_world_build,
    camera_capture
);
criterion_main!(benches);
