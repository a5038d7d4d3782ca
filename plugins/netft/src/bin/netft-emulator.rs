//! `netft-emulator`: an ATI Net F/T on 127.0.0.1, for tests and emulated-hardware runs.
//!
//! ```text
//! netft-emulator [--port P] [--rate-hz HZ] [--drop-every N] [--wrench FX,FY,FZ,TX,TY,TZ]
//!                [--offset FX,FY,FZ,TX,TY,TZ] [--status BITS --status-after-s S]
//!                [--silent-after-s S] [--counts-per-force C] [--counts-per-torque C]
//!                [--feed-port P]
//! ```
//!
//! With `--feed-port P` it also listens on 127.0.0.1:P for the reading to stream: datagrams of
//! six big-endian f64 (Fx, Fy, Fz in N, Tx, Ty, Tz in N·m, sensor frame), as `sim-rig --feed`
//! sends the simulated phantom's contact force.
//!
//! Prints `listening on ADDR` once the socket is bound, then serves until killed (or, with
//! `--exit-after-s S`, for S seconds). Forces in N, torques in N·m, times in s.

use std::net::UdpSocket;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use seebelow_plugin_netft::emulator::{Emulator, EmulatorConfig};

/// The command line, parsed.
struct Args {
    port: u16,
    cfg: EmulatorConfig,
    wrench: [f64; 6],
    status: u32,
    status_after_s: Option<f64>,
    silent_after_s: Option<f64>,
    exit_after_s: Option<f64>,
    feed_port: Option<u16>,
}

fn six(v: &str) -> Result<[f64; 6], String> {
    let parts: Vec<f64> = v
        .split(',')
        .map(|p| p.trim().parse::<f64>().map_err(|e| format!("`{p}`: {e}")))
        .collect::<Result<_, _>>()?;
    parts
        .try_into()
        .map_err(|p: Vec<f64>| format!("expected 6 comma-separated numbers, got {}", p.len()))
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        port: 0,
        cfg: EmulatorConfig::default(),
        wrench: [0.0; 6],
        status: 0,
        status_after_s: None,
        silent_after_s: None,
        exit_after_s: None,
        feed_port: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let value = it.next().ok_or_else(|| format!("{flag} needs a value"))?;
        let num = |v: &str| v.parse::<f64>().map_err(|e| format!("{flag} {v}: {e}"));
        match flag.as_str() {
            "--port" => a.port = value.parse().map_err(|e| format!("--port {value}: {e}"))?,
            "--rate-hz" => a.cfg.rate_hz = num(&value)?,
            "--drop-every" => {
                a.cfg.drop_every = value.parse().map_err(|e| format!("--drop-every: {e}"))?
            }
            "--wrench" => a.wrench = six(&value)?,
            "--offset" => a.cfg.offset = six(&value)?,
            "--counts-per-force" => a.cfg.counts_per_force = num(&value)?,
            "--counts-per-torque" => a.cfg.counts_per_torque = num(&value)?,
            "--status" => {
                let v = value.trim_start_matches("0x");
                a.status = u32::from_str_radix(v, 16).map_err(|e| format!("--status: {e}"))?
            }
            "--status-after-s" => a.status_after_s = Some(num(&value)?),
            "--silent-after-s" => a.silent_after_s = Some(num(&value)?),
            "--exit-after-s" => a.exit_after_s = Some(num(&value)?),
            "--feed-port" => {
                a.feed_port = Some(
                    value
                        .parse()
                        .map_err(|e| format!("--feed-port {value}: {e}"))?,
                )
            }
            other => return Err(format!("unknown option {other}")),
        }
    }
    Ok(a)
}

fn main() -> ExitCode {
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("netft-emulator: {e}");
            return ExitCode::from(2);
        }
    };
    let emu = match Emulator::start_on(args.port, args.cfg.clone()) {
        Ok(e) => e,
        Err(e) => {
            eprintln!("netft-emulator: cannot bind 127.0.0.1:{}: {e}", args.port);
            return ExitCode::FAILURE;
        }
    };
    emu.set_wrench(args.wrench);
    let emu = std::sync::Arc::new(emu);
    if let Some(port) = args.feed_port {
        let feed = match UdpSocket::bind(("127.0.0.1", port)) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("netft-emulator: cannot bind the feed port 127.0.0.1:{port}: {e}");
                return ExitCode::FAILURE;
            }
        };
        let emu = emu.clone();
        std::thread::spawn(move || feed_wrenches(&feed, &emu));
    }
    println!("listening on {}", emu.addr());
    let start = Instant::now();
    loop {
        let t = start.elapsed().as_secs_f64();
        if args.status_after_s.is_some_and(|s| t >= s) {
            emu.set_status(args.status);
        }
        if args.silent_after_s.is_some_and(|s| t >= s) {
            emu.pause(true);
        }
        if args.exit_after_s.is_some_and(|s| t >= s) {
            return ExitCode::SUCCESS;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Streams the wrench of every feed datagram (six big-endian f64) until the socket fails.
fn feed_wrenches(feed: &UdpSocket, emu: &Emulator) {
    let mut buf = [0u8; 64];
    while let Ok(n) = feed.recv(&mut buf) {
        if n != 48 {
            continue;
        }
        let mut w = [0.0; 6];
        for (i, c) in buf[..48].chunks_exact(8).enumerate() {
            let mut b = [0u8; 8];
            b.copy_from_slice(c);
            w[i] = f64::from_be_bytes(b);
        }
        if w.iter().all(|v| v.is_finite()) {
            emu.set_wrench(w);
        }
    }
}
