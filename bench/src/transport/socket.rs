//! The copy-based baseline: a Unix domain stream socket, every payload byte written with
//! `write_all` and read with `read_exact` (two copies through the kernel per hop, and the
//! receiver blocked in `read`): what a middleware that serialises into a socket does at best.
//!
//! The socket lives in Linux's abstract namespace (`\0myoflow-bench-<tag>`): nothing to clean
//! up on disk, and the tag keeps runs apart.

use super::{Endpoint, HopSpec, STALL};
use crate::Error;
use std::io::{ErrorKind, Read, Write};
use std::os::linux::net::SocketAddrExt;
use std::os::unix::net::{SocketAddr, UnixListener, UnixStream};

pub(crate) struct SocketEndpoint {
    listener: Option<UnixListener>,
    stream: Option<UnixStream>,
    /// The one buffer messages are written from and read into.
    buf: Vec<u8>,
    transport: &'static str,
}

fn address(spec: &HopSpec) -> Result<SocketAddr, Error> {
    let name = format!("myoflow-bench-{}", spec.tag);
    SocketAddr::from_abstract_name(name.as_bytes())
        .map_err(|e| Error::io(format!("uds: abstract socket name {name:?}"), e))
}

impl SocketEndpoint {
    /// The ping side: listens; the connection is accepted once the pong side is ready.
    pub(crate) fn bind(spec: &HopSpec) -> Result<Self, Error> {
        let listener = UnixListener::bind_addr(&address(spec)?)
            .map_err(|e| Error::io("uds: binding the abstract socket", e))?;
        Ok(SocketEndpoint {
            listener: Some(listener),
            stream: None,
            buf: vec![0; spec.size],
            transport: spec.kind.name(),
        })
    }

    /// The pong side: connects to the listening ping side.
    pub(crate) fn connect(spec: &HopSpec) -> Result<Self, Error> {
        let stream = UnixStream::connect_addr(&address(spec)?)
            .map_err(|e| Error::io("uds: connecting to the ping side", e))?;
        let mut ep = SocketEndpoint {
            listener: None,
            stream: None,
            buf: vec![0; spec.size],
            transport: spec.kind.name(),
        };
        ep.adopt(stream)?;
        Ok(ep)
    }

    fn adopt(&mut self, stream: UnixStream) -> Result<(), Error> {
        stream
            .set_read_timeout(Some(STALL))
            .map_err(|e| Error::io("uds: setting the read timeout", e))?;
        self.stream = Some(stream);
        Ok(())
    }
}

impl Endpoint for SocketEndpoint {
    fn peer_ready(&mut self) -> Result<(), Error> {
        if let Some(listener) = self.listener.take() {
            let (stream, _) = listener
                .accept()
                .map_err(|e| Error::io("uds: accepting the pong side", e))?;
            self.adopt(stream)?;
        }
        Ok(())
    }

    fn send(&mut self, len: usize, fill: impl FnOnce(&mut [u8])) -> Result<(), Error> {
        if self.buf.len() < len {
            self.buf.resize(len, 0);
        }
        let stream = connected(&mut self.stream, self.transport)?;
        fill(&mut self.buf[..len]);
        stream
            .write_all(&self.buf[..len])
            .map_err(|e| Error::io("uds: writing a message", e))
    }

    fn recv<R>(&mut self, read: impl FnOnce(&[u8]) -> R) -> Result<R, Error> {
        let transport = self.transport;
        match connected(&mut self.stream, transport)?.read_exact(&mut self.buf) {
            Ok(()) => Ok(read(&self.buf)),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                Err(Error::Stalled {
                    transport,
                    seconds: STALL.as_secs(),
                })
            }
            Err(e) => Err(Error::io("uds: reading a message", e)),
        }
    }
}

fn connected<'a>(
    stream: &'a mut Option<UnixStream>,
    transport: &'static str,
) -> Result<&'a mut UnixStream, Error> {
    stream.as_mut().ok_or(Error::Protocol {
        transport,
        problem: "not connected".into(),
    })
}
