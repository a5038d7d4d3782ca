//! Cost of one simulated second of the 1 kHz loop in contact: 1000 × (robot step + load-cell read).

use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{UnitQuaternion, Vector3};
use seebelow_plugin_sim::{
    LoadCellConfig, RobotConfig, SimLoadCell, SimRobot, SimWorld, WorldConfig,
};
use seebelow_sdk::{Context, ForceSensor, Plugin, Robot, RobotCommand, SceneSource, Vec3};

fn loop_in_contact(c: &mut Criterion) {
    let world = Arc::new(SimWorld::new(WorldConfig::default(), &Context::new(1, 0)).unwrap());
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
    c.bench_function("sim_1s_loop_1khz_in_contact", |b| {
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

fn camera_capture(c: &mut Criterion) {
    let world = Arc::new(SimWorld::new(WorldConfig::default(), &Context::new(1, 0)).unwrap());
    let ctx = Context::new(1, 0).with_world(world);
    let mut cam = seebelow_plugin_sim::SimCamera::new(Default::default(), &ctx).unwrap();
    c.bench_function("camera_capture_848x480_stride2", |b| {
        b.iter(|| std::hint::black_box(cam.capture().unwrap().len()))
    });
}

criterion_group!(benches, loop_in_contact, camera_capture);
criterion_main!(benches);
