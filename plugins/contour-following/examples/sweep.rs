//! Tuning aid: palpates cells at increasing distance from the default hemisphere's centre in
//! the simulator (in process, no runtime) and prints what the strategy measured.
//!
//! `cargo run --release -p seebelow-plugin-contour-following --example sweep`

use std::sync::Arc;

use nalgebra::Vector3;
use seebelow_control::gravity::{GravityCompensator, GravityConfig};
use seebelow_control::palpation::{ContourConfig, Palpation, ProbeConfig};
use seebelow_plugin_sim::{
    LoadCellConfig, RobotConfig, SimLoadCell, SimRobot, SimWorld, WorldConfig,
};
use seebelow_sdk::*;

fn main() {
    let mut wc = WorldConfig::default();
    wc.pose.position = [0.0, 0.0, 0.0];
    let world = Arc::new(SimWorld::new(wc, &Context::new(1, 0)).unwrap());
    let ctx = Context::new(1, 0).with_world(world.clone());
    let rc = RobotConfig {
        initial_position: [0.0, 0.0, 0.05],
        workspace_min: [-0.3, -0.3, -0.1],
        workspace_max: [0.3, 0.3, 0.6],
        ..RobotConfig::default()
    };
    let mut robot = SimRobot::new(rc, &ctx).unwrap();
    let mut cell = SimLoadCell::new(LoadCellConfig::default(), &ctx).unwrap();
    let comp = GravityCompensator::new(GravityConfig {
        gravity_compensation: true,
        offset_n: [0.03, -0.02, 0.8],
        tip_mass_kg: 0.05,
        gravity_m_s2: 9.80665,
    })
    .unwrap();
    let contour = std::env::args().nth(1).is_some_and(|a| a == "contour");
    let mut pal =
        Palpation::new(ProbeConfig::default(), contour.then(ContourConfig::default)).unwrap();
    let zb = -0.019;
    let dt = 1e-3;
    for i in 0..=32 {
        let r = i as f64 * 0.0005;
        let (x, y) = (r * 0.8, r * 0.6);
        let (s, n) = world.phantom().surface_at(x, y).unwrap();
        let target = GridCell {
            u: 0,
            v: 0,
            point: Vec3::new(s.x, s.y, s.z + 0.0003),
            normal: Vec3::from(n),
            valid: 1,
        };
        let mut state = robot.state().unwrap();
        let read = |cell: &mut SimLoadCell, t| comp.compensate(&cell.read(t).unwrap());
        let mut input = ControlInput {
            t: state.t,
            dt,
            robot: state,
            force: read(&mut cell, state.t),
        };
        pal.begin(&target, &input).unwrap();
        let mut wps = Vec::new();
        let mut fmax_meas: f64 = 0.0;
        let mut fmax_cmd: f64 = 0.0;
        let mut vmax: f64 = 0.0;
        loop {
            let st = pal.step(&input);
            if st.emit_waypoint != 0 {
                wps.push(st.waypoint.na());
            }
            if st.status == StrategyStatus::Done {
                break;
            }
            fmax_cmd = fmax_cmd.max(st.command.wrench.force.norm());
            robot.command(&st.command).unwrap();
            state = robot.step(dt).unwrap();
            input = ControlInput {
                t: state.t,
                dt,
                robot: state,
                force: read(&mut cell, state.t),
            };
            fmax_meas = fmax_meas.max(input.force.force.norm());
            if input.force.force.norm() > 0.5 {
                vmax = vmax.max(state.twist.linear.norm());
            }
            if state.fault != 0 {
                println!("FAULT {}", state.fault);
                break;
            }
        }
        let o = pal.outcome();
        let c = Vector3::new(0.0, 0.0, zb);
        let dev: Vec<f64> = wps.iter().map(|w| (w - c).norm() - 0.010 - 0.005).collect();
        let maxdev = dev.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        let endr = wps
            .last()
            .map(|w| (w.x * w.x + w.y * w.y).sqrt())
            .unwrap_or(f64::NAN);
        let endz = wps.last().map(|w| w.z - zb).unwrap_or(f64::NAN);
        let rim = (((endr - 0.010).powi(2) + endz * endz).sqrt() - 0.005) * 1e3;
        let mean = dev.iter().sum::<f64>() / dev.len().max(1) as f64 * 1e3;
        let minv = dev.iter().fold(f64::INFINITY, |a, b| a.min(*b)) * 1e3;
        let maxv = dev.iter().fold(f64::NEG_INFINITY, |a, b| a.max(*b)) * 1e3;
        if contour {
            println!(
                "   vmax={:5.3} end h={:5.2}mm rim-offset={:5.2}mm dev mean={:5.2} min={:5.2} max={:5.2}",
                vmax,
                endz * 1e3,
                rim,
                mean,
                minv,
                maxv
            );
        }
        println!(
            "r={:5.1}mm hit={} d={:5.2}mm k={:7.1} fmax={:5.2} dur={:5.2}s meas={:5.2} cmd={:5.2} wps={:3} end_r={:5.2}mm maxdev={:5.2}mm end={:?}",
            r * 1e3,
            o.hit,
            o.displacement * 1e3,
            o.stiffness,
            o.max_force,
            o.duration,
            fmax_meas,
            fmax_cmd,
            wps.len(),
            endr * 1e3,
            maxdev * 1e3,
            pal.contour_end()
        );
    }
}
