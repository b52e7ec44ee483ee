//! A CDR writer as ROS 2 serialises messages (the encapsulation header, then each primitive
//! aligned to its size from the end of the header, strings with their NUL counted), for tests
//! that build rosbag2-style payloads.

/// A CDR payload under construction.
pub struct CdrWriter {
    body: Vec<u8>,
    big_endian: bool,
}

impl CdrWriter {
    pub fn new(big_endian: bool) -> Self {
        Self {
            body: Vec::new(),
            big_endian,
        }
    }

    fn align(&mut self, n: usize) {
        while !self.body.len().is_multiple_of(n) {
            self.body.push(0);
        }
    }

    fn raw<const N: usize>(&mut self, mut le: [u8; N]) -> &mut Self {
        self.align(N);
        if self.big_endian {
            le.reverse();
        }
        self.body.extend_from_slice(&le);
        self
    }

    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.body.push(v);
        self
    }

    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.raw(v.to_le_bytes())
    }

    pub fn f32(&mut self, v: f32) -> &mut Self {
        self.raw(v.to_le_bytes())
    }

    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.raw(v.to_le_bytes())
    }

    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.body.extend_from_slice(s.as_bytes());
        self.body.push(0);
        self
    }

    /// A `uint8[]` sequence.
    pub fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.u32(b.len() as u32);
        self.body.extend_from_slice(b);
        self
    }

    /// `std_msgs/Header`.
    pub fn header(&mut self, stamp_ns: u64, frame: &str) -> &mut Self {
        self.u32((stamp_ns / 1_000_000_000) as u32)
            .u32((stamp_ns % 1_000_000_000) as u32)
            .string(frame)
    }

    /// `geometry_msgs/Pose` (or a `Transform`: the same layout).
    pub fn pose(&mut self, t: [f64; 3], q: [f64; 4]) -> &mut Self {
        for v in t.into_iter().chain(q) {
            self.f64(v);
        }
        self
    }

    /// The payload: encapsulation header and body.
    pub fn finish(&self) -> Vec<u8> {
        let mut out = vec![0, u8::from(!self.big_endian), 0, 0];
        out.extend_from_slice(&self.body);
        out
    }
}
