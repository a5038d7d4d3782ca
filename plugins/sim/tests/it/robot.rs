//! The simulated arm's dynamics, modes and faults.

use crate::common;

use common::*;
use nalgebra::Vector3;
use seebelow_plugin_sim::config::SurfaceKind;
use seebelow_plugin_sim::{RobotConfig, SimRobot, WorldConfig};
use seebelow_sdk::{Plugin, Pose, Quat, Robot, RobotCommand, Vec3, fault};

fn setup(cfg: RobotConfig) -> (std::sync::Arc<seebelow_plugin_sim::SimWorld>, SimRobot) {
    let mut wc = WorldConfig::default();
    wc.surface.kind = SurfaceKind::Flat;
    let w = world(wc, 3);
    let r = SimRobot::new(cfg, &ctx(&w, 3)).unwrap();
    (w, r)
}

fn down_q() -> Quat {
    down().into()
}

#[test]
fn missing_world_is_a_config_error() {
    let err = SimRobot::new(RobotConfig::default(), &seebelow_sdk::Context::new(0, 0))
        .err()
        .unwrap();
    assert_eq!(err.kind, seebelow_sdk::ErrorKind::Config);
    assert!(err.message.contains("sim-world"), "{}", err.message);
}

#[test]
fn hold_keeps_the_initial_pose() {
    let (_, mut r) = setup(RobotConfig::default());
    let s0 = r.state().unwrap();
    let mut s = s0;
    for _ in 0..2000 {
        s = r.step(1e-3).unwrap();
    }
    assert!((s.pose.position.na() - s0.pose.position.na()).norm() < 1e-9);
    assert!((s.t - 2.0).abs() < 1e-9);
    assert_eq!(s.fault, fault::NONE);
}

#[test]
fn pose_mode_tracks_a_target() {
    let (_, mut r) = setup(RobotConfig::default());
    let target = Vec3::new(0.45, 0.05, 0.08);
    let q = nalgebra::UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.3, 0.2);
    r.command(&RobotCommand::pose(Pose {
        position: target,
        orientation: q.into(),
    }))
    .unwrap();
    let mut s = r.state().unwrap();
    for _ in 0..3000 {
        s = r.step(1e-3).unwrap();
    }
    assert!(
        (s.pose.position.na() - target.na()).norm() < 1e-5,
        "{:?}",
        s.pose.position
    );
    assert!(s.pose.orientation.na().angle_to(&q) < 1e-9);
    assert!(s.twist.linear.norm() < 1e-4);
}

#[test]
fn orientation_is_rate_limited() {
    let cfg = RobotConfig::default();
    let rate = cfg.max_angular_speed;
    let (_, mut r) = setup(cfg);
    let q0 = r.state().unwrap().pose.orientation.na();
    let q = nalgebra::UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.8, 0.0);
    let p = r.state().unwrap().pose.position;
    r.command(&RobotCommand::pose(Pose {
        position: p,
        orientation: q.into(),
    }))
    .unwrap();
    let mut s = r.state().unwrap();
    for _ in 0..100 {
        s = r.step(1e-3).unwrap();
    }
    let turned = s.pose.orientation.na().angle_to(&q0);
    assert!((turned - rate * 0.1).abs() < 1e-6, "turned {turned}");
    assert!((s.twist.angular.norm() - rate).abs() < 1e-6);
}

#[test]
fn free_wrench_motion_reaches_terminal_velocity() {
    let cfg = RobotConfig::default();
    let (m, b) = (cfg.mass, cfg.damping);
    let (_, mut r) = setup(cfg);
    r.command(&RobotCommand::wrench(Vec3::new(1.0, 0.0, 0.0), down_q()))
        .unwrap();
    let mut s = r.state().unwrap();
    let t_end = 0.2;
    for _ in 0..200 {
        s = r.step(1e-3).unwrap();
    }
    // m·v' = F − b·v: v(t) = F/b·(1 − e^{−b t/m}).
    let expect = 1.0 / b * (1.0 - (-b * t_end / m).exp());
    assert!(
        (s.twist.linear.x - expect).abs() < 5e-3 * expect,
        "{} vs {expect}",
        s.twist.linear.x
    );
}

/// A robot config with the damping an impedance controller would add.
fn damped() -> RobotConfig {
    RobotConfig {
        damping: 150.0,
        ..RobotConfig::default()
    }
}

#[test]
fn pressing_on_the_tumor_settles_at_the_commanded_force() {
    let (w, mut r) = setup(damped());
    let apex = w.phantom().tumor_top(0).unwrap();
    // Start at the skin over the apex, then push down with 8 N.
    let a = w.phantom().tip_radius();
    w.set_tip(Vector3::new(apex.x, apex.y, a), down()).unwrap();
    r.command(&RobotCommand::wrench(Vec3::new(0.0, 0.0, -8.0), down_q()))
        .unwrap();
    let mut s = r.state().unwrap();
    for _ in 0..3000 {
        s = r.step(1e-3).unwrap();
        assert!(s.is_finite());
    }
    assert_eq!(s.fault, fault::NONE);
    let c = w.snapshot().unwrap().contact;
    assert!((c.force.z - 8.0).abs() < 0.05, "{:?}", c.force);
    // The external-wrench estimate is the contact force plus its noise.
    assert!((s.wrench_ext.force.z - 8.0).abs() < 1.5);
}

#[test]
fn stiff_contact_gains_no_energy() {
    // A hard 200 N push with the arm's light default damping: the tip may bounce, but with
    // a constant downward push it can never climb back above where it started at rest.
    let cfg = RobotConfig {
        force_limit: 1e6,
        ..RobotConfig::default()
    };
    let (w, mut r) = setup(cfg);
    let apex = w.phantom().tumor_top(0).unwrap();
    let z0 = w.phantom().tip_radius() + 1e-3;
    w.set_tip(Vector3::new(apex.x, apex.y, z0), down()).unwrap();
    r.command(&RobotCommand::wrench(Vec3::new(0.0, 0.0, -200.0), down_q()))
        .unwrap();
    for _ in 0..2000 {
        let s = r.step(1e-3).unwrap();
        assert!(
            s.pose.position.z <= z0 + 1e-6,
            "climbed to {}",
            s.pose.position.z
        );
    }
}

#[test]
fn stiff_contact_settles_with_damping() {
    let cfg = RobotConfig {
        force_limit: 1e6,
        ..damped()
    };
    let (w, mut r) = setup(cfg);
    let apex = w.phantom().tumor_top(0).unwrap();
    w.set_tip(
        Vector3::new(apex.x, apex.y, w.phantom().tip_radius()),
        down(),
    )
    .unwrap();
    r.command(&RobotCommand::wrench(Vec3::new(0.0, 0.0, -200.0), down_q()))
        .unwrap();
    let mut s = r.state().unwrap();
    for _ in 0..2000 {
        s = r.step(1e-3).unwrap();
    }
    let c = w.snapshot().unwrap().contact;
    assert!((c.force.z - 200.0).abs() < 0.5, "{:?}", c.force);
    assert!(s.twist.linear.norm() < 1e-3);
}

#[test]
fn force_limit_trips_a_fault_and_holds() {
    let (w, mut r) = setup(RobotConfig::default());
    let apex = w.phantom().tumor_top(0).unwrap();
    w.set_tip(Vector3::new(apex.x, apex.y, 0.004), down())
        .unwrap();
    r.command(&RobotCommand::wrench(Vec3::new(0.0, 0.0, -60.0), down_q()))
        .unwrap();
    let mut s = r.state().unwrap();
    let mut tripped_at = None;
    for i in 0..3000 {
        s = r.step(1e-3).unwrap();
        if s.fault != 0 && tripped_at.is_none() {
            tripped_at = Some(i);
        }
    }
    assert!(tripped_at.is_some());
    assert_eq!(s.fault & fault::FORCE_LIMIT, fault::FORCE_LIMIT);
    // New commands are ignored: it keeps holding.
    let p = s.pose.position;
    r.command(&RobotCommand::pose(Pose {
        position: Vec3::new(0.5, 0.0, 0.2),
        orientation: down_q(),
    }))
    .unwrap();
    for _ in 0..500 {
        s = r.step(1e-3).unwrap();
    }
    assert!(
        (s.pose.position.na() - p.na()).norm() < 2e-3,
        "{:?} vs {p:?}",
        s.pose.position
    );
    assert_ne!(s.fault, 0);
}

#[test]
fn leaving_the_workspace_trips_a_fault() {
    let (_, mut r) = setup(RobotConfig::default());
    r.command(&RobotCommand::pose(Pose {
        position: Vec3::new(0.5, 0.0, 1.0),
        orientation: down_q(),
    }))
    .unwrap();
    let mut s = r.state().unwrap();
    for _ in 0..3000 {
        s = r.step(1e-3).unwrap();
    }
    assert_eq!(s.fault, fault::WORKSPACE);
    assert!(
        s.pose.position.z < 0.61 && s.pose.position.z > 0.59,
        "{:?}",
        s.pose.position
    );
}

#[test]
fn non_finite_command_is_a_fault() {
    let (_, mut r) = setup(RobotConfig::default());
    r.command(&RobotCommand::wrench(
        Vec3::new(f64::NAN, 0.0, 0.0),
        down_q(),
    ))
    .unwrap();
    let s = r.step(1e-3).unwrap();
    assert_eq!(s.fault, fault::BAD_COMMAND);
    assert!(r.step(f64::NAN).is_err());
}

#[test]
fn same_seed_same_run() {
    let run = |seed: u64| {
        let mut wc = WorldConfig::default();
        wc.surface.kind = SurfaceKind::Flat;
        let w = world(wc, seed);
        let mut r = SimRobot::new(RobotConfig::default(), &ctx(&w, seed)).unwrap();
        r.command(&RobotCommand::wrench(Vec3::new(0.0, 0.0, -3.0), down_q()))
            .unwrap();
        (0..500).map(|_| r.step(1e-3).unwrap()).collect::<Vec<_>>()
    };
    assert_eq!(run(5), run(5));
    assert_ne!(run(5), run(6));
}

#[test]
fn bad_config_names_the_key() {
    let w = world(WorldConfig::default(), 1);
    let cfg = RobotConfig {
        mass: -1.0,
        ..RobotConfig::default()
    };
    let err = SimRobot::new(cfg, &ctx(&w, 1)).err().unwrap();
    assert_eq!(err.key.as_deref(), Some("mass"));
}
