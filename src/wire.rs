//! Protocol buffers' wire format, the writing half: what the TensorBoard event files
//! ([`crate::tfevents`]) and the ONNX graphs ([`crate::model::onnx`]) are made of. A message
//! is its fields in order, each a key (field number and wire type) and a value: a varint, 4
//! or 8 little-endian bytes, or a length-prefixed run of bytes (strings, bytes and nested
//! messages). Repeated fields are written one element per key, which every parser accepts.

/// A message being written.
#[derive(Debug, Default, Clone)]
pub struct Message(pub Vec<u8>);

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

impl Message {
    pub fn new() -> Message {
        Message::default()
    }

    fn key(&mut self, field: u32, wire: u8) {
        varint(&mut self.0, ((field as u64) << 3) | wire as u64);
    }

    /// An integer field (int32, int64, uint64, enum, bool); negative values as 10 bytes.
    pub fn int(mut self, field: u32, v: i64) -> Message {
        self.key(field, 0);
        varint(&mut self.0, v as u64);
        self
    }

    pub fn float(mut self, field: u32, v: f32) -> Message {
        self.key(field, 5);
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn double(mut self, field: u32, v: f64) -> Message {
        self.key(field, 1);
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn bytes(mut self, field: u32, b: &[u8]) -> Message {
        self.key(field, 2);
        varint(&mut self.0, b.len() as u64);
        self.0.extend_from_slice(b);
        self
    }

    pub fn string(self, field: u32, s: &str) -> Message {
        self.bytes(field, s.as_bytes())
    }

    pub fn message(self, field: u32, m: &Message) -> Message {
        self.bytes(field, &m.0)
    }

    pub fn into_bytes(self) -> Vec<u8> {
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_encode_as_the_protobuf_documentation_shows() {
        // The encoding guide's examples: field 1 = 150 is 08 96 01; field 2 = "testing".
        assert_eq!(Message::new().int(1, 150).0, [0x08, 0x96, 0x01]);
        let s = Message::new().string(2, "testing").0;
        assert_eq!(&s[..2], &[0x12, 0x07]);
        assert_eq!(&s[2..], b"testing");
        // A negative int64 takes ten bytes.
        assert_eq!(Message::new().int(1, -1).0.len(), 11);
        assert_eq!(Message::new().float(1, 1.0).0, [0x0d, 0, 0, 0x80, 0x3f]);
    }
}
