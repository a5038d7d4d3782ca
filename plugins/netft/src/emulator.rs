//! An RDT server that plays an ATI Net F/T on a UDP socket: it answers the RDT commands and
//! streams records at a configurable rate, with a configurable reading, offset, packet loss and
//! status bits. Tests use it over 127.0.0.1; a pipeline run can feed it the simulator's
//! contact force through [`Emulator::set_wrench`].

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::rdt::{Record, Request, command};

/// How the emulated sensor behaves.
#[derive(Clone, Debug, PartialEq)]
pub struct EmulatorConfig {
    /// Records per second while streaming (Hz).
    pub rate_hz: f64,
    /// Counts per newton.
    pub counts_per_force: f64,
    /// Counts per newton-metre.
    pub counts_per_torque: f64,
    /// The reading's offset before a software bias (Fx … Tz, N and N·m), as a real gauge has.
    pub offset: [f64; 6],
    /// Drop every `n`-th record (its sequence number is used up, so the gap shows); 0 drops
    /// none.
    pub drop_every: u32,
}

impl Default for EmulatorConfig {
    fn default() -> Self {
        Self {
            rate_hz: 1000.0,
            counts_per_force: 1_000_000.0,
            counts_per_torque: 1_000_000.0,
            offset: [0.0; 6],
            drop_every: 0,
        }
    }
}

#[derive(Default)]
struct Shared {
    wrench: Mutex<[f64; 6]>,
    commands: Mutex<Vec<u16>>,
    status: AtomicU32,
    paused: AtomicBool,
    stop: AtomicBool,
    sent: AtomicU64,
    dropped: AtomicU64,
}

/// A running emulator; dropping it stops it.
pub struct Emulator {
    addr: SocketAddr,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl Emulator {
    /// Starts an emulator on 127.0.0.1 (a free port).
    pub fn start(cfg: EmulatorConfig) -> std::io::Result<Emulator> {
        Self::start_on(0, cfg)
    }

    /// Starts an emulator on 127.0.0.1:`port` (0: a free port).
    pub fn start_on(port: u16, cfg: EmulatorConfig) -> std::io::Result<Emulator> {
        let socket = UdpSocket::bind(("127.0.0.1", port))?;
        let addr = socket.local_addr()?;
        let shared = Arc::new(Shared::default());
        let inner = shared.clone();
        let thread = std::thread::Builder::new()
            .name("netft-emulator".into())
            .spawn(move || serve(&socket, &cfg, &inner))?;
        Ok(Emulator {
            addr,
            shared,
            thread: Some(thread),
        })
    }
    /// Where it listens.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }
    /// Sets the wrench it measures (Fx, Fy, Fz in N; Tx, Ty, Tz in N·m; sensor frame).
    pub fn set_wrench(&self, wrench: [f64; 6]) {
        *self
            .shared
            .wrench
            .lock()
            .unwrap_or_else(PoisonError::into_inner) = wrench;
    }
    /// Sets the status word of the records it sends (0: healthy).
    pub fn set_status(&self, status: u32) {
        self.shared.status.store(status, Ordering::SeqCst);
    }
    /// Stops (`true`) or resumes sending records without a stop command: a sensor gone silent.
    pub fn pause(&self, paused: bool) {
        self.shared.paused.store(paused, Ordering::SeqCst);
    }
    /// The commands received so far, in order.
    pub fn commands(&self) -> Vec<u16> {
        self.shared
            .commands
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }
    /// Records sent so far.
    pub fn sent(&self) -> u64 {
        self.shared.sent.load(Ordering::SeqCst)
    }
    /// Records dropped so far (`drop_every`).
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::SeqCst)
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The reading in counts: the wrench plus the offset, minus the bias.
fn counts(cfg: &EmulatorConfig, wrench: &[f64; 6], bias: &[i32; 6]) -> [i32; 6] {
    let mut out = [0i32; 6];
    for i in 0..6 {
        let per = if i < 3 {
            cfg.counts_per_force
        } else {
            cfg.counts_per_torque
        };
        let raw = ((wrench[i] + cfg.offset[i]) * per).round() as i64;
        out[i] = (raw - i64::from(bias[i])).clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32;
    }
    out
}

fn serve(socket: &UdpSocket, cfg: &EmulatorConfig, shared: &Shared) {
    let period = Duration::from_secs_f64(1.0 / cfg.rate_hz.max(1.0));
    let mut client: Option<SocketAddr> = None;
    let mut next = Instant::now();
    let (mut rdt_sequence, mut ft_sequence) = (0u32, 0u32);
    let mut bias = [0i32; 6];
    let mut buf = [0u8; 64];
    while !shared.stop.load(Ordering::SeqCst) {
        let wait = next
            .saturating_duration_since(Instant::now())
            .clamp(Duration::from_micros(100), Duration::from_millis(5));
        let _ = socket.set_read_timeout(Some(wait));
        if let Ok((n, from)) = socket.recv_from(&mut buf)
            && let Some(req) = Request::decode(&buf[..n])
        {
            shared
                .commands
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .push(req.command);
            let wrench = *shared.wrench.lock().unwrap_or_else(PoisonError::into_inner);
            match req.command {
                command::START_REALTIME | command::START_BUFFERED => {
                    client = Some(from);
                    next = Instant::now();
                }
                command::STOP => client = None,
                command::SET_SOFTWARE_BIAS => bias = counts(cfg, &wrench, &[0; 6]),
                _ => {}
            }
        }
        let Some(to) = client else { continue };
        // Every record that is due (a late wake-up sends the backlog, as a sensor's clock
        // does not wait for this thread), at most a second of them.
        let mut due = 0;
        while !shared.paused.load(Ordering::SeqCst) && Instant::now() >= next && due < 1000 {
            next += period;
            due += 1;
            rdt_sequence = rdt_sequence.wrapping_add(1);
            ft_sequence = ft_sequence.wrapping_add(4);
            if cfg.drop_every > 0 && rdt_sequence % cfg.drop_every == 0 {
                shared.dropped.fetch_add(1, Ordering::SeqCst);
                continue;
            }
            let wrench = *shared.wrench.lock().unwrap_or_else(PoisonError::into_inner);
            let record = Record {
                rdt_sequence,
                ft_sequence,
                status: shared.status.load(Ordering::SeqCst),
                counts: counts(cfg, &wrench, &bias),
            };
            if socket.send_to(&record.encode(), to).is_ok() {
                shared.sent.fetch_add(1, Ordering::SeqCst);
            }
        }
        if shared.paused.load(Ordering::SeqCst) {
            next = Instant::now();
        }
    }
}
