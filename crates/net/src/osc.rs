//! A small, strict OSC 1.0 decoder (messages and bundles), enough for the VMC protocol.
//! Every malformed input is an error, never a panic.

/// One OSC argument.
#[derive(Debug, Clone, PartialEq)]
pub enum OscArg {
    /// `i`: 32-bit integer.
    Int(i32),
    /// `f`: 32-bit float.
    Float(f32),
    /// `s`: string.
    Str(String),
    /// `b`: blob.
    Blob(Vec<u8>),
    /// `T` / `F`.
    Bool(bool),
    /// `d`: 64-bit float.
    Double(f64),
    /// `h`: 64-bit integer.
    Long(i64),
}

/// An OSC message.
#[derive(Debug, Clone, PartialEq)]
pub struct OscMessage {
    /// Address pattern, e.g. `/VMC/Ext/Bone/Pos`.
    pub address: String,
    /// Arguments.
    pub args: Vec<OscArg>,
}

/// Why an OSC packet was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum OscError {
    /// Ran out of bytes.
    #[error("OSC packet truncated at byte {0}")]
    Truncated(usize),
    /// A string without its terminator or not UTF-8.
    #[error("bad OSC string at byte {0}")]
    BadString(usize),
    /// Not a message or bundle.
    #[error("not an OSC message or bundle (starts with {0:#04x})")]
    NotOsc(u8),
    /// Unknown type tag.
    #[error("unsupported OSC type tag `{0}`")]
    BadTag(char),
    /// Bundles nested too deep.
    #[error("OSC bundles nested deeper than 8")]
    TooDeep,
}

struct Cursor<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], OscError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.b.len()).ok_or(OscError::Truncated(self.pos))?;
        let s = &self.b[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn u32(&mut self) -> Result<u32, OscError> {
        let s = self.take(4)?;
        Ok(u32::from_be_bytes([s[0], s[1], s[2], s[3]]))
    }
    fn u64(&mut self) -> Result<u64, OscError> {
        let s = self.take(8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(s);
        Ok(u64::from_be_bytes(a))
    }
    fn string(&mut self) -> Result<String, OscError> {
        let start = self.pos;
        let rest = &self.b[self.pos.min(self.b.len())..];
        let nul = rest.iter().position(|&c| c == 0).ok_or(OscError::BadString(start))?;
        let s = std::str::from_utf8(&rest[..nul]).map_err(|_| OscError::BadString(start))?.to_string();
        let padded = (nul + 4) & !3;
        self.take(padded).map_err(|_| OscError::BadString(start))?;
        Ok(s)
    }
}

/// Decodes a packet into its messages (bundles flattened, in order).
pub fn decode_packet(bytes: &[u8]) -> Result<Vec<OscMessage>, OscError> {
    let mut out = Vec::new();
    decode_into(bytes, 0, &mut out)?;
    Ok(out)
}

fn decode_into(bytes: &[u8], depth: usize, out: &mut Vec<OscMessage>) -> Result<(), OscError> {
    if depth > 8 {
        return Err(OscError::TooDeep);
    }
    match bytes.first() {
        Some(b'#') => {
            let mut c = Cursor { b: bytes, pos: 0 };
            if c.string()? != "#bundle" {
                return Err(OscError::NotOsc(b'#'));
            }
            c.u64()?; // time tag: VMC senders use "immediately"
            while c.pos < bytes.len() {
                let n = c.u32()? as usize;
                let inner = c.take(n)?;
                decode_into(inner, depth + 1, out)?;
            }
            Ok(())
        }
        Some(b'/') => {
            let mut c = Cursor { b: bytes, pos: 0 };
            let address = c.string()?;
            let mut args = Vec::new();
            if c.pos < bytes.len() {
                let tags = c.string()?;
                let mut chars = tags.chars();
                if chars.next() != Some(',') {
                    return Err(OscError::BadTag(tags.chars().next().unwrap_or('?')));
                }
                for t in chars {
                    args.push(match t {
                        'i' => OscArg::Int(c.u32()? as i32),
                        'f' => OscArg::Float(f32::from_bits(c.u32()?)),
                        's' | 'S' => OscArg::Str(c.string()?),
                        'b' => {
                            let n = c.u32()? as usize;
                            let data = c.take(n)?.to_vec();
                            c.take((4 - n % 4) % 4)?;
                            OscArg::Blob(data)
                        }
                        'T' => OscArg::Bool(true),
                        'F' => OscArg::Bool(false),
                        'd' => OscArg::Double(f64::from_bits(c.u64()?)),
                        'h' => OscArg::Long(c.u64()? as i64),
                        'N' | 'I' => continue,
                        other => return Err(OscError::BadTag(other)),
                    });
                }
            }
            out.push(OscMessage { address, args });
            Ok(())
        }
        Some(&b) => Err(OscError::NotOsc(b)),
        None => Err(OscError::Truncated(0)),
    }
}
