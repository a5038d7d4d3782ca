//! `sim-rig`: the simulated arm, phantom and load cell as a real-time process, for the
//! emulators of real devices (the deoxys emulator drives it; docs/hardware.md).
//!
//! ```text
//! sim-rig --config EXPERIMENT.toml [--seed N] [--rate-hz 1000] [--state-hz 500]
//!         [--feed HOST:PORT]
//! ```
//!
//! It builds `sim-world`, `sim-robot` and `sim-loadcell` from the experiment file's `[world]`,
//! `[robot]` and `[force_sensor]` tables (the plugin keys are ignored) and steps them in real
//! time at `--rate-hz`. It reads commands on stdin, one per line, and applies the newest:
//!
//! - `G x y z qw qx qy qz kx ky kz`: an impedance goal for the reported end-effector frame
//!   (m, unit quaternion, N/m), critically damped, as an OSC controller tracks its goal;
//! - `H`: hold where the arm is (no controller).
//!
//! It writes the state at `--state-hz` on stdout: `S t x y z qw qx qy qz fx fy fz tx ty tz
//! fault` (s, the end-effector pose, the arm's external-wrench estimate in N and N·m, base
//! frame, and the sim's fault bits), and, with `--feed`, sends the load cell's reading (sensor
//! frame) to `netft-emulator --feed-port` as six big-endian f64 per tick. It exits when stdin
//! closes, so it never outlives the emulator that started it.

use std::io::{BufRead, Write};
use std::net::UdpSocket;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, TryRecvError};
use std::time::{Duration, Instant};

use seebelow_plugin_sim::{SimLoadCell, SimRobot, SimWorld};
use seebelow_sdk::toml::{Table, Value};
use seebelow_sdk::{
    Context, ForceSensor, Impedance, Plugin, Pose, Quat, Robot, RobotCommand, Vec3,
};

/// The command line, parsed.
struct Args {
    config: String,
    seed: Option<u64>,
    rate_hz: f64,
    state_hz: f64,
    feed: Option<String>,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        config: String::new(),
        seed: None,
        rate_hz: 1000.0,
        state_hz: 500.0,
        feed: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let value = it.next().ok_or_else(|| format!("{flag} needs a value"))?;
        let num = |v: &str| v.parse::<f64>().map_err(|e| format!("{flag} {v}: {e}"));
        match flag.as_str() {
            "--config" => a.config = value,
            "--seed" => a.seed = Some(value.parse().map_err(|e| format!("--seed: {e}"))?),
            "--rate-hz" => a.rate_hz = num(&value)?,
            "--state-hz" => a.state_hz = num(&value)?,
            "--feed" => a.feed = Some(value),
            other => return Err(format!("unknown option {other}")),
        }
    }
    if a.config.is_empty() {
        return Err("--config EXPERIMENT.toml is required".into());
    }
    if !(a.rate_hz >= 10.0 && a.state_hz > 0.0 && a.state_hz <= a.rate_hz) {
        return Err("need --rate-hz ≥ 10 and 0 < --state-hz ≤ --rate-hz".into());
    }
    Ok(a)
}

/// The plugin config of table `name` (its `plugin` key dropped).
fn section<T: seebelow_sdk::serde::de::DeserializeOwned>(
    doc: &Table,
    name: &str,
) -> Result<T, String> {
    let mut table = match doc.get(name) {
        Some(Value::Table(t)) => t.clone(),
        Some(_) => return Err(format!("`{name}` is not a table")),
        None => Table::new(),
    };
    table.remove("plugin");
    let text = seebelow_sdk::toml::to_string(&table).map_err(|e| format!("[{name}]: {e}"))?;
    seebelow_sdk::parse_config(&text).map_err(|e| format!("[{name}]: {e}"))
}

/// The simulated devices.
struct Rig {
    robot: SimRobot,
    cell: SimLoadCell,
}

fn build(a: &Args) -> Result<Rig, String> {
    let text = std::fs::read_to_string(&a.config).map_err(|e| format!("{}: {e}", a.config))?;
    let doc: Table = text.parse().map_err(|e| format!("{}: {e}", a.config))?;
    let seed = a.seed.unwrap_or_else(|| {
        doc.get("experiment")
            .and_then(|e| e.get("seed"))
            .and_then(Value::as_integer)
            .map_or(1, |s| s.unsigned_abs())
    });
    let ctx = Context::new(seed, 0);
    let world = Arc::new(
        SimWorld::new(section(&doc, "world")?, &ctx).map_err(|e| format!("[world]: {e}"))?,
    );
    let ctx = ctx.with_world(world);
    let robot =
        SimRobot::new(section(&doc, "robot")?, &ctx).map_err(|e| format!("[robot]: {e}"))?;
    let cell = SimLoadCell::new(section(&doc, "force_sensor")?, &ctx)
        .map_err(|e| format!("[force_sensor]: {e}"))?;
    Ok(Rig { robot, cell })
}

/// A command line of stdin, or why it is not one.
fn command(line: &str) -> Result<RobotCommand, String> {
    let mut words = line.split_whitespace();
    match words.next() {
        Some("H") => Ok(RobotCommand::hold()),
        Some("G") => {
            let v: Vec<f64> = words
                .map(|w| w.parse::<f64>().map_err(|e| format!("`{w}`: {e}")))
                .collect::<Result<_, _>>()?;
            let [x, y, z, qw, qx, qy, qz, kx, ky, kz] = v[..] else {
                return Err(format!("G takes 10 numbers, got {}", v.len()));
            };
            let target = Pose {
                position: Vec3::new(x, y, z),
                orientation: Quat {
                    w: qw,
                    x: qx,
                    y: qy,
                    z: qz,
                },
            };
            let imp = Impedance {
                stiffness_n_per_m: Vec3::new(kx, ky, kz),
                damping_ratio: 1.0,
                ..Impedance::default()
            };
            let cmd = RobotCommand::impedance(target, imp, Vec3::ZERO);
            match cmd.is_finite() {
                true => Ok(cmd),
                false => Err("a goal must be finite with stiffness ≥ 0".into()),
            }
        }
        _ => Err(format!("unknown command `{line}`")),
    }
}

/// Reads stdin's lines on a thread; the channel closes with stdin.
fn stdin_lines() -> Receiver<String> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// The newest valid command queued on `lines` (`Some(None)`: none new; `None`: stdin closed).
fn newest(lines: &Receiver<String>) -> Option<Option<RobotCommand>> {
    let mut cmd = None;
    loop {
        match lines.try_recv() {
            Ok(line) => match command(&line) {
                Ok(c) => cmd = Some(c),
                Err(e) => eprintln!("sim-rig: {e}"),
            },
            Err(TryRecvError::Empty) => return Some(cmd),
            Err(TryRecvError::Disconnected) => return None,
        }
    }
}

/// The load cell's reading as netft-emulator's feed takes it: six big-endian f64.
fn feed_datagram(f: &seebelow_sdk::ForceSample) -> [u8; 48] {
    let mut buf = [0u8; 48];
    let w = [
        f.force.x, f.force.y, f.force.z, f.torque.x, f.torque.y, f.torque.z,
    ];
    for (c, v) in buf.chunks_exact_mut(8).zip(w) {
        c.copy_from_slice(&v.to_be_bytes());
    }
    buf
}

/// The state as a stdout line.
fn state_line(s: &seebelow_sdk::RobotState) -> String {
    let (p, q, w) = (s.pose.position, s.pose.orientation, s.wrench_ext);
    let v = [
        s.t, p.x, p.y, p.z, q.w, q.x, q.y, q.z, w.force.x, w.force.y, w.force.z, w.torque.x,
        w.torque.y, w.torque.z,
    ];
    let numbers: Vec<String> = v.iter().map(f64::to_string).collect();
    format!("S {} {}\n", numbers.join(" "), s.fault)
}

fn run(a: &Args, mut rig: Rig) -> Result<(), String> {
    let feed = match &a.feed {
        Some(addr) => {
            let s = UdpSocket::bind("127.0.0.1:0").map_err(|e| format!("feed socket: {e}"))?;
            s.connect(addr).map_err(|e| format!("--feed {addr}: {e}"))?;
            Some(s)
        }
        None => None,
    };
    let dt = 1.0 / a.rate_hz;
    let every = (a.rate_hz / a.state_hz).round().max(1.0) as u64;
    let lines = stdin_lines();
    let mut cmd = RobotCommand::hold();
    let mut out = std::io::stdout().lock();
    let mut next = Instant::now();
    for tick in 0u64.. {
        match newest(&lines) {
            Some(Some(c)) => cmd = c,
            Some(None) => {}
            None => return Ok(()),
        }
        rig.robot.command(&cmd).map_err(|e| e.to_string())?;
        let s = rig.robot.step(dt).map_err(|e| e.to_string())?;
        let f = rig.cell.read(s.t).map_err(|e| e.to_string())?;
        if let Some(feed) = &feed {
            let _ = feed.send(&feed_datagram(&f));
        }
        if tick % every == 0 {
            let line = state_line(&s);
            if out
                .write_all(line.as_bytes())
                .and_then(|()| out.flush())
                .is_err()
            {
                return Ok(());
            }
        }
        // Real time: sleep to the next tick; after a long stall, resynchronise instead of
        // racing through the backlog.
        next += Duration::from_secs_f64(dt);
        let now = Instant::now();
        if now > next + Duration::from_secs_f64(10.0 * dt) {
            next = now;
        } else if next > now {
            std::thread::sleep(next - now);
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let result = parse().and_then(|a| {
        let rig = build(&a)?;
        run(&a, rig)
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sim-rig: {e}");
            ExitCode::FAILURE
        }
    }
}
