//! Typed decode errors: what was wrong with a packet and where.

/// Why a packet was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The packet ends before its content does.
    #[error("packet truncated at bit {at_bit}")]
    Truncated {
        /// Bit offset where more data was needed.
        at_bit: usize,
    },
    /// Not a vistel pose packet.
    #[error("bad magic {0:#06x} (not a vistel pose packet)")]
    BadMagic(u16),
    /// A wire-format version this build does not speak.
    #[error("unsupported wire version {0} (this build speaks version 1)")]
    Version(u8),
    /// A field holds an impossible value.
    #[error("malformed packet: {what} at bit {at_bit}")]
    Malformed {
        /// Which field.
        what: &'static str,
        /// Bit offset.
        at_bit: usize,
    },
    /// A delta refers to a baseline the receiver does not have.
    #[error("delta against baseline {wanted}, but the receiver holds {held:?}")]
    MissingBaseline {
        /// The baseline sequence the packet needs.
        wanted: u16,
        /// The baseline the decoder was given.
        held: Option<u16>,
    },
    /// Bytes left after the content.
    #[error("{0} unexpected trailing bytes")]
    Trailing(usize),
    /// Over the size limit.
    #[error("packet of {0} bytes is over the {max}-byte limit", max = crate::codec::MAX_PACKET)]
    TooLarge(usize),
}

/// Result alias for decoding.
pub type DecodeResult<T> = Result<T, DecodeError>;
