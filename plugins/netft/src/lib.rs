//! `netft`: an ATI Net F/T (or Axia) force/torque sensor over RDT/UDP ([`rdt`]).
//!
//! At creation it binds a UDP socket, sends the software bias (tare) when `bias_at_start`, then
//! starts high-speed streaming, and waits up to `connect_timeout_s` for the first record (so
//! `seebelow check` fails on an unreachable sensor, naming `address`). A receiver thread decodes
//! every record (big-endian counts → N and N·m with `counts_per_force`, `counts_per_torque`) and
//! counts RDT sequence gaps as lost packets. `read` never blocks on the network: it returns the
//! latest record, as a dropout (`valid = 0`) when it is older than `receive_timeout_s` (the
//! safety stage retracts after `[safety] sensor_timeout_s` of those), with the packets lost
//! since the previous read in `lost` and the sensor's status word in `status` (non-zero: a
//! fault, the safety stage retracts). The sensor has no IMU (`has_orientation = 0`): the core
//! takes its orientation from the robot's pose. Dropping the plugin stops the stream.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

pub mod emulator;
pub mod rdt;

use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use seebelow_sdk::serde::{Deserialize, Serialize};
use seebelow_sdk::*;

use rdt::{Record, Request, command};

/// Config of [`NetFt`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", deny_unknown_fields, default)]
pub struct NetFtConfig {
    /// The sensor's IP address or host name.
    pub address: String,
    /// Its RDT port.
    pub port: u16,
    /// Counts per newton (the sensor's `cfgcpf`, on its web page or in `netftapi2.xml`).
    pub counts_per_force: f64,
    /// Counts per newton-metre (`cfgcpt`).
    pub counts_per_torque: f64,
    /// Tare the sensor when the plugin starts (RDT software bias).
    pub bias_at_start: bool,
    /// A record older than this is reported as a dropout (s).
    pub receive_timeout_s: f64,
    /// Longest wait for the first record at start (s).
    pub connect_timeout_s: f64,
}

impl Default for NetFtConfig {
    fn default() -> Self {
        Self {
            address: "192.168.1.1".into(),
            port: rdt::PORT,
            counts_per_force: 1_000_000.0,
            counts_per_torque: 1_000_000.0,
            bias_at_start: true,
            receive_timeout_s: 0.01,
            connect_timeout_s: 1.0,
        }
    }
}

/// What the receiver thread shares with `read`.
#[derive(Default)]
struct Received {
    latest: Option<(Record, Instant)>,
    /// Packets lost since the last `read`.
    lost: u64,
    /// Packets lost since the start.
    total_lost: u64,
}

/// The Net F/T: a UDP link and the thread that receives its records.
pub struct NetFt {
    cfg: NetFtConfig,
    socket: UdpSocket,
    received: Arc<Mutex<Received>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

fn config_check(cfg: &NetFtConfig) -> PluginResult<SocketAddr> {
    let positive = |key: &str, v: f64, max: f64| match v.is_finite() && v > 0.0 && v <= max {
        true => Ok(()),
        false => Err(PluginError::config(
            key,
            format!("must be finite, > 0 and ≤ {max}, got {v}"),
        )),
    };
    positive("counts_per_force", cfg.counts_per_force, 1e12)?;
    positive("counts_per_torque", cfg.counts_per_torque, 1e12)?;
    positive("receive_timeout_s", cfg.receive_timeout_s, 1.0)?;
    positive("connect_timeout_s", cfg.connect_timeout_s, 60.0)?;
    (cfg.address.as_str(), cfg.port)
        .to_socket_addrs()
        .ok()
        .and_then(|mut a| a.next())
        .ok_or_else(|| PluginError::config("address", format!("cannot resolve `{}`", cfg.address)))
}

fn io(what: &str, e: std::io::Error) -> PluginError {
    PluginError::new(format!("netft: {what}: {e}"))
}

impl NetFt {
    fn send(&self, command: u16) -> std::io::Result<()> {
        let req = Request { command, count: 0 };
        self.socket.send(&req.encode()).map(|_| ())
    }

    /// Packets lost since the start.
    pub fn total_lost(&self) -> u64 {
        self.lock().total_lost
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Received> {
        self.received.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// Receives records until `stop`, keeping the latest and counting sequence gaps.
fn receive(socket: UdpSocket, received: Arc<Mutex<Received>>, stop: Arc<AtomicBool>) {
    let mut buf = [0u8; 64];
    let mut previous: Option<u32> = None;
    while !stop.load(Ordering::SeqCst) {
        let Ok(n) = socket.recv(&mut buf) else {
            continue;
        };
        let Some(record) = Record::decode(&buf[..n]) else {
            continue;
        };
        let lost = match previous {
            // A repeated or older packet (reordered by the network): not news.
            Some(p)
                if record.rdt_sequence.wrapping_sub(p) > u32::MAX / 2
                    || record.rdt_sequence == p =>
            {
                continue;
            }
            Some(p) => u64::from(rdt::lost_between(p, record.rdt_sequence)),
            None => 0,
        };
        previous = Some(record.rdt_sequence);
        let mut r = received.lock().unwrap_or_else(PoisonError::into_inner);
        r.latest = Some((record, Instant::now()));
        r.lost += lost;
        r.total_lost += lost;
    }
}

impl Plugin for NetFt {
    type Config = NetFtConfig;
    const NAME: &'static str = "netft";
    const DESCRIPTION: &'static str =
        "ATI Net F/T or Axia force/torque sensor over RDT/UDP (no IMU: orientation from the robot)";

    fn new(cfg: NetFtConfig, _: &Context) -> PluginResult<Self> {
        let addr = config_check(&cfg)?;
        let socket = UdpSocket::bind(if addr.is_ipv4() {
            "0.0.0.0:0"
        } else {
            "[::]:0"
        })
        .map_err(|e| io("cannot bind a UDP socket", e))?;
        socket
            .connect(addr)
            .map_err(|e| PluginError::config("address", format!("cannot reach {addr}: {e}")))?;
        socket
            .set_read_timeout(Some(Duration::from_millis(20)))
            .map_err(|e| io("socket timeout", e))?;
        let receiver = socket.try_clone().map_err(|e| io("socket", e))?;
        let received = Arc::new(Mutex::new(Received::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let (r, s) = (received.clone(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("netft-rx".into())
            .spawn(move || receive(receiver, r, s))
            .map_err(|e| io("cannot start the receiver thread", e))?;
        let sensor = NetFt {
            cfg,
            socket,
            received,
            stop,
            thread: Some(thread),
        };
        if sensor.cfg.bias_at_start {
            sensor
                .send(command::SET_SOFTWARE_BIAS)
                .map_err(|e| io("sending the software bias", e))?;
        }
        sensor
            .send(command::START_REALTIME)
            .map_err(|e| io("starting the stream", e))?;
        let deadline = Instant::now() + Duration::from_secs_f64(sensor.cfg.connect_timeout_s);
        while sensor.lock().latest.is_none() {
            if Instant::now() > deadline {
                return Err(PluginError::config(
                    "address",
                    format!(
                        "no RDT record from {addr} within connect_timeout_s = {} s (sensor off, wrong address, or a firewall on UDP {})",
                        sensor.cfg.connect_timeout_s, sensor.cfg.port
                    ),
                ));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        Ok(sensor)
    }
}

impl ForceSensor for NetFt {
    fn read(&mut self, t: f64) -> PluginResult<ForceSample> {
        let (cpf, cpt, timeout) = (
            self.cfg.counts_per_force,
            self.cfg.counts_per_torque,
            self.cfg.receive_timeout_s,
        );
        let mut r = self.lock();
        let lost = u32::try_from(std::mem::take(&mut r.lost)).unwrap_or(u32::MAX);
        let Some((record, at)) = r.latest else {
            return Ok(ForceSample {
                t,
                lost,
                ..ForceSample::default()
            });
        };
        let c = record.counts.map(f64::from);
        let mut s = ForceSample::without_imu(
            t,
            Vec3::new(c[0] / cpf, c[1] / cpf, c[2] / cpf),
            Vec3::new(c[3] / cpt, c[4] / cpt, c[5] / cpt),
        );
        s.valid = u8::from(at.elapsed().as_secs_f64() <= timeout);
        s.sequence = u64::from(record.rdt_sequence);
        s.lost = lost;
        s.status = record.status;
        Ok(s)
    }
}

impl Drop for NetFt {
    fn drop(&mut self) {
        let _ = self.send(command::STOP);
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

seebelow_sdk::export_plugins!(force_sensor: NetFt);

#[cfg(test)]
mod tests {
    use super::*;
    use emulator::{Emulator, EmulatorConfig};

    fn sensor(emu: &Emulator, cfg: NetFtConfig) -> PluginResult<NetFt> {
        let cfg = NetFtConfig {
            address: emu.addr().ip().to_string(),
            port: emu.addr().port(),
            ..cfg
        };
        NetFt::new(cfg, &Context::new(1, 0))
    }

    /// Reads until `f` holds or 2 s pass.
    fn read_until(s: &mut NetFt, f: impl Fn(&ForceSample) -> bool) -> ForceSample {
        let deadline = Instant::now() + Duration::from_secs(2);
        loop {
            let r = s.read(0.0).unwrap();
            if f(&r) || Instant::now() > deadline {
                return r;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    #[test]
    fn counts_become_newtons_and_newton_metres() {
        let emu = Emulator::start(EmulatorConfig {
            counts_per_force: 1_000_000.0,
            counts_per_torque: 250_000.0,
            ..EmulatorConfig::default()
        })
        .unwrap();
        emu.set_wrench([1.5, -2.25, 10.0, 0.1, -0.2, 0.004]);
        let mut s = sensor(
            &emu,
            NetFtConfig {
                counts_per_torque: 250_000.0,
                bias_at_start: false,
                ..NetFtConfig::default()
            },
        )
        .unwrap();
        let r = read_until(&mut s, |r| r.valid == 1);
        assert_eq!((r.valid, r.has_orientation, r.status), (1, 0, 0));
        assert_eq!(r.force, Vec3::new(1.5, -2.25, 10.0));
        // 0.1 N·m · 250 000 = 25 000 counts; 0.004 → 1 000 counts.
        assert_eq!(r.torque, Vec3::new(0.1, -0.2, 0.004));
        assert!(r.sequence > 0);
        drop(s);
        // The plugin started the stream and stopped it when dropped.
        std::thread::sleep(Duration::from_millis(20));
        assert_eq!(emu.commands(), vec![command::START_REALTIME, command::STOP]);
    }

    #[test]
    fn the_software_bias_tares_the_reading_at_start() {
        let emu = Emulator::start(EmulatorConfig {
            offset: [0.4, -0.3, 2.0, 0.01, 0.0, -0.02],
            ..EmulatorConfig::default()
        })
        .unwrap();
        let mut s = sensor(&emu, NetFtConfig::default()).unwrap();
        let r = read_until(&mut s, |r| r.valid == 1);
        assert_eq!((r.force, r.torque), (Vec3::ZERO, Vec3::ZERO), "{r:?}");
        emu.set_wrench([0.0, 0.0, -3.0, 0.0, 0.0, 0.0]);
        let r = read_until(&mut s, |r| r.force.z != 0.0);
        assert_eq!(r.force, Vec3::new(0.0, 0.0, -3.0));
        assert_eq!(
            emu.commands()[..2],
            [command::SET_SOFTWARE_BIAS, command::START_REALTIME]
        );
        // Without the bias the offset shows.
        let emu2 = Emulator::start(EmulatorConfig {
            offset: [0.4, -0.3, 2.0, 0.01, 0.0, -0.02],
            ..EmulatorConfig::default()
        })
        .unwrap();
        let mut s2 = sensor(
            &emu2,
            NetFtConfig {
                bias_at_start: false,
                ..NetFtConfig::default()
            },
        )
        .unwrap();
        let r = read_until(&mut s2, |r| r.valid == 1);
        assert_eq!(r.force, Vec3::new(0.4, -0.3, 2.0));
    }

    #[test]
    fn lost_packets_are_counted_from_sequence_gaps() {
        let emu = Emulator::start(EmulatorConfig {
            rate_hz: 2000.0,
            drop_every: 10,
            ..EmulatorConfig::default()
        })
        .unwrap();
        let mut s = sensor(&emu, NetFtConfig::default()).unwrap();
        let mut lost = 0u64;
        let end = Instant::now() + Duration::from_secs(5);
        while emu.dropped() < 30 && Instant::now() < end {
            lost += u64::from(s.read(0.0).unwrap().lost);
            std::thread::sleep(Duration::from_millis(1));
        }
        emu.pause(true);
        std::thread::sleep(Duration::from_millis(20));
        lost += u64::from(s.read(0.0).unwrap().lost);
        let dropped = emu.dropped();
        assert!(dropped >= 30, "{dropped}");
        // Every dropped record but possibly the last (no packet after it yet) shows as a gap.
        assert!(
            lost == dropped || lost + 1 == dropped,
            "lost {lost}, dropped {dropped}"
        );
        assert_eq!(s.total_lost(), lost);
    }

    #[test]
    fn status_bits_and_silence_reach_the_sample() {
        let emu = Emulator::start(EmulatorConfig::default()).unwrap();
        let mut s = sensor(&emu, NetFtConfig::default()).unwrap();
        assert_eq!(read_until(&mut s, |r| r.valid == 1).status, 0);
        emu.set_status(0x8000_0001);
        assert_eq!(read_until(&mut s, |r| r.status != 0).status, 0x8000_0001);
        // A sensor gone silent: dropouts once the last record is older than the timeout.
        emu.pause(true);
        let r = read_until(&mut s, |r| r.valid == 0);
        assert_eq!(r.valid, 0);
        emu.pause(false);
        assert_eq!(read_until(&mut s, |r| r.valid == 1).valid, 1);
    }

    #[test]
    fn an_unreachable_sensor_is_a_config_error_at_start() {
        // A socket that never answers.
        let silent = UdpSocket::bind("127.0.0.1:0").unwrap();
        let a = silent.local_addr().unwrap();
        let start = Instant::now();
        let err = NetFt::new(
            NetFtConfig {
                address: a.ip().to_string(),
                port: a.port(),
                connect_timeout_s: 0.2,
                ..NetFtConfig::default()
            },
            &Context::new(1, 0),
        )
        .err()
        .unwrap();
        assert!(start.elapsed() < Duration::from_secs(1));
        assert_eq!(err.key.as_deref(), Some("address"));
        assert!(err.message.contains("no RDT record"), "{}", err.message);
        let bad = NetFt::new(
            NetFtConfig {
                counts_per_force: 0.0,
                ..NetFtConfig::default()
            },
            &Context::new(1, 0),
        )
        .err()
        .unwrap();
        assert_eq!(bad.key.as_deref(), Some("counts_per_force"));
    }
}
