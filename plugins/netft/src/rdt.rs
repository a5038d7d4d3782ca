//! ATI's Raw Data Transfer (RDT) protocol over UDP, as the Net F/T and Axia speak it
//! (`../shared/notes/hardware.md`): port 49152, every field big-endian.
//!
//! * A request is 8 bytes: `u16` header `0x1234`, `u16` command, `u32` sample count
//!   (0 = stream until told to stop).
//! * A record is 36 bytes: `u32` RDT sequence (one per packet, so a gap is a lost packet),
//!   `u32` F/T sequence (the sensor's internal sample counter), `u32` status (0 healthy), then
//!   `i32` Fx, Fy, Fz, Tx, Ty, Tz in counts.

/// The RDT port.
pub const PORT: u16 = 49152;
/// The request header.
pub const HEADER: u16 = 0x1234;
/// Length of a request (bytes).
pub const REQUEST_LEN: usize = 8;
/// Length of a record (bytes).
pub const RECORD_LEN: usize = 36;

/// RDT commands.
pub mod command {
    /// Stop streaming.
    pub const STOP: u16 = 0x0000;
    /// Start high-speed real-time streaming.
    pub const START_REALTIME: u16 = 0x0002;
    /// Start buffered streaming.
    pub const START_BUFFERED: u16 = 0x0003;
    /// Start multi-unit streaming.
    pub const START_MULTI_UNIT: u16 = 0x0004;
    /// Reset the threshold latch.
    pub const RESET_THRESHOLD_LATCH: u16 = 0x0041;
    /// Set the software bias (tare) to the current reading.
    pub const SET_SOFTWARE_BIAS: u16 = 0x0042;
}

/// A request to the sensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Request {
    /// One of [`command`].
    pub command: u16,
    /// Samples to send (0: until stopped).
    pub count: u32,
}

impl Request {
    /// The 8 bytes on the wire.
    pub fn encode(&self) -> [u8; REQUEST_LEN] {
        let mut b = [0u8; REQUEST_LEN];
        b[0..2].copy_from_slice(&HEADER.to_be_bytes());
        b[2..4].copy_from_slice(&self.command.to_be_bytes());
        b[4..8].copy_from_slice(&self.count.to_be_bytes());
        b
    }
    /// A request read from the wire; `None` for a wrong length or header.
    pub fn decode(b: &[u8]) -> Option<Request> {
        if b.len() != REQUEST_LEN || u16::from_be_bytes([b[0], b[1]]) != HEADER {
            return None;
        }
        Some(Request {
            command: u16::from_be_bytes([b[2], b[3]]),
            count: u32::from_be_bytes([b[4], b[5], b[6], b[7]]),
        })
    }
}

/// One record from the sensor.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Record {
    /// Packet counter.
    pub rdt_sequence: u32,
    /// The sensor's internal sample counter.
    pub ft_sequence: u32,
    /// Status bits (0: healthy).
    pub status: u32,
    /// Fx, Fy, Fz, Tx, Ty, Tz in counts.
    pub counts: [i32; 6],
}

impl Record {
    /// The 36 bytes on the wire.
    pub fn encode(&self) -> [u8; RECORD_LEN] {
        let mut b = [0u8; RECORD_LEN];
        b[0..4].copy_from_slice(&self.rdt_sequence.to_be_bytes());
        b[4..8].copy_from_slice(&self.ft_sequence.to_be_bytes());
        b[8..12].copy_from_slice(&self.status.to_be_bytes());
        for (i, c) in self.counts.iter().enumerate() {
            b[12 + 4 * i..16 + 4 * i].copy_from_slice(&c.to_be_bytes());
        }
        b
    }
    /// A record read from the wire; `None` unless it is exactly [`RECORD_LEN`] bytes.
    pub fn decode(b: &[u8]) -> Option<Record> {
        if b.len() != RECORD_LEN {
            return None;
        }
        let u = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        let mut counts = [0i32; 6];
        for (k, c) in counts.iter_mut().enumerate() {
            *c = u(12 + 4 * k) as i32;
        }
        Some(Record {
            rdt_sequence: u(0),
            ft_sequence: u(4),
            status: u(8),
            counts,
        })
    }
}

/// Packets lost between two RDT sequence numbers (the counter wraps at 2³²).
pub fn lost_between(previous: u32, next: u32) -> u32 {
    next.wrapping_sub(previous).wrapping_sub(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_is_eight_big_endian_bytes() {
        let r = Request {
            command: command::START_REALTIME,
            count: 0,
        };
        assert_eq!(r.encode(), [0x12, 0x34, 0x00, 0x02, 0, 0, 0, 0]);
        let bias = Request {
            command: command::SET_SOFTWARE_BIAS,
            count: 0x0102_0304,
        };
        assert_eq!(bias.encode(), [0x12, 0x34, 0x00, 0x42, 1, 2, 3, 4]);
        assert_eq!(Request::decode(&bias.encode()), Some(bias));
        assert_eq!(Request::decode(&[0x43, 0x21, 0, 2, 0, 0, 0, 0]), None);
        assert_eq!(Request::decode(&[0x12, 0x34, 0, 2]), None);
    }

    #[test]
    fn a_record_decodes_from_bytes_written_by_hand() {
        // sequence 7, ft sequence 0x01020304, status 0x80000000, Fz = −1 000 000, Tx = 258.
        let mut b = vec![0, 0, 0, 7, 1, 2, 3, 4, 0x80, 0, 0, 0];
        b.extend([0, 0, 0, 0]); // Fx
        b.extend([0, 0, 0, 0]); // Fy
        b.extend([0xFF, 0xF0, 0xBD, 0xC0]); // Fz = −1 000 000
        b.extend([0, 0, 1, 2]); // Tx = 258
        b.extend([0, 0, 0, 0]);
        b.extend([0x7F, 0xFF, 0xFF, 0xFF]); // Tz = i32::MAX
        let r = Record::decode(&b).unwrap();
        assert_eq!(r.rdt_sequence, 7);
        assert_eq!(r.ft_sequence, 0x0102_0304);
        assert_eq!(r.status, 0x8000_0000);
        assert_eq!(r.counts, [0, 0, -1_000_000, 258, 0, i32::MAX]);
        assert_eq!(r.encode().to_vec(), b);
        assert_eq!(Record::decode(&b[..35]), None);
    }

    #[test]
    fn lost_packets_are_sequence_gaps_across_the_wrap() {
        assert_eq!(lost_between(5, 6), 0);
        assert_eq!(lost_between(5, 9), 3);
        assert_eq!(lost_between(u32::MAX, 0), 0);
        assert_eq!(lost_between(u32::MAX - 1, 2), 3);
    }
}
