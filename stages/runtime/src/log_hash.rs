//! The lockstep log hash: one number over every message a stage published, in order.
//!
//! Two runs of a lockstep pipeline are equal exactly when every stage published the same
//! bytes on the same services in the same order; comparing one 64-bit value per run is what
//! makes that cheap to check in CI. The stage runtime folds each sample in as it is sent, and
//! the in-process runner folds the same bytes with the same function, so both modes agree.
//! xxh3 keeps a 3.1 MB stereo frame at a fraction of a millisecond.

use crate::wire::{Element, Message};
use myoflow_schema::Service;
use xxhash_rust::xxh3::Xxh3;

/// Running hash over published messages (order-sensitive).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LogHash(u64);

impl Default for LogHash {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl LogHash {
    /// Nothing published yet.
    pub const EMPTY: LogHash = LogHash(0x6d79_6f66_6c6f_7731);

    pub fn value(self) -> u64 {
        self.0
    }

    /// Folds one message: its service, its header bytes and its payload bytes.
    pub fn mix_parts(&mut self, service: Service, header: &[u8], payload: &[u8]) {
        let mut h = Xxh3::with_seed(self.0);
        h.update(service.suffix().as_bytes());
        h.update(&(header.len() as u64).to_le_bytes());
        h.update(header);
        h.update(payload);
        self.0 = h.digest();
    }

    /// Folds a fixed-size message.
    pub fn mix_message<T: Message>(&mut self, service: Service, value: &T) {
        self.mix_parts(service, bytes_of(value), &[]);
    }

    /// Folds a slice message with its user header.
    pub fn mix_slice<E: Element, H: Message>(
        &mut self,
        service: Service,
        header: &H,
        payload: &[E],
    ) {
        self.mix_parts(service, bytes_of(header), slice_bytes(payload));
    }

    /// One value for a whole pipeline from its stages' hashes, in stage order.
    pub fn combine(stage_hashes: impl IntoIterator<Item = u64>) -> u64 {
        let mut h = Xxh3::with_seed(0);
        for v in stage_hashes {
            h.update(&v.to_le_bytes());
        }
        h.digest()
    }
}

/// The bytes of a schema message.
pub fn bytes_of<T: Message>(value: &T) -> &[u8] {
    // SAFETY: `Message` types are repr(C) without padding (see its safety contract), so every
    // byte is initialised; the slice borrows `value`.
    unsafe { core::slice::from_raw_parts((value as *const T).cast::<u8>(), size_of::<T>()) }
}

/// The bytes of a slice payload.
pub fn slice_bytes<E: Element>(payload: &[E]) -> &[u8] {
    // SAFETY: elements are plain numbers (no padding); the slice borrows `payload`.
    unsafe { core::slice::from_raw_parts(payload.as_ptr().cast::<u8>(), size_of_val(payload)) }
}
