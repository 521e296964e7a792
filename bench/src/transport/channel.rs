//! The in-process lower bound: two threads, two bounded crossbeam channels, and one
//! preallocated buffer whose ownership travels ping → pong → ping (nothing is copied; a
//! `Vec` move is three words). The receiver blocks in `recv` (crossbeam spins briefly, then
//! parks the thread).

use super::{Endpoint, STALL};
use crate::Error;
use crossbeam::channel::{Receiver, RecvTimeoutError, Sender, bounded};

const TRANSPORT: &str = "crossbeam";

pub(crate) struct ChannelEndpoint {
    tx: Sender<Vec<u8>>,
    rx: Receiver<Vec<u8>>,
    /// The buffer while this side owns it.
    buf: Option<Vec<u8>>,
}

/// The ping end (owning the buffer of `size` bytes) and the pong end.
pub(crate) fn pair(size: usize) -> (ChannelEndpoint, ChannelEndpoint) {
    let (fwd_tx, fwd_rx) = bounded(1);
    let (back_tx, back_rx) = bounded(1);
    (
        ChannelEndpoint {
            tx: fwd_tx,
            rx: back_rx,
            buf: Some(vec![0; size]),
        },
        ChannelEndpoint {
            tx: back_tx,
            rx: fwd_rx,
            buf: None,
        },
    )
}

impl Endpoint for ChannelEndpoint {
    fn send(&mut self, len: usize, fill: impl FnOnce(&mut [u8])) -> Result<(), Error> {
        let Some(mut buf) = self.buf.take() else {
            return Err(Error::Protocol {
                transport: TRANSPORT,
                problem: "nothing to send: the buffer is still with the other side".into(),
            });
        };
        if buf.len() != len {
            buf.resize(len, 0);
        }
        fill(&mut buf);
        self.tx.send(buf).map_err(|_| Error::Peer {
            transport: TRANSPORT,
            problem: "the other side hung up".into(),
        })
    }

    fn recv<R>(&mut self, read: impl FnOnce(&[u8]) -> R) -> Result<R, Error> {
        let buf = self.rx.recv_timeout(STALL).map_err(|e| match e {
            RecvTimeoutError::Timeout => Error::Stalled {
                transport: TRANSPORT,
                seconds: STALL.as_secs(),
            },
            RecvTimeoutError::Disconnected => Error::Peer {
                transport: TRANSPORT,
                problem: "the other side hung up".into(),
            },
        })?;
        let r = read(&buf);
        self.buf = Some(buf);
        Ok(r)
    }
}
