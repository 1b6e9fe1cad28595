//! cannelloni over TCP (SPEC.md §7.3): the daemon is a TCP client to a
//! gateway (an Ethernet-CAN gateway running cannelloni as a TCP server, or
//! the rig emulator). Both peers send `CANNELLONIv1`, then frames back to
//! back. The same stream code serves the emulator's server side.

use super::{CanReader, CanTransport, CanWriter};
use firmware_protocol::can::CanFrame;
use firmware_protocol::cannelloni::{self, HANDSHAKE, Item, MAX_ENCODED_CLASSIC, StreamDecoder, StreamOutcome};
use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

/// A negotiated cannelloni TCP stream.
#[derive(Debug)]
pub struct CannelloniTcp {
    stream: TcpStream,
    peer: SocketAddr,
}

impl CannelloniTcp {
    /// Connect to `gateway` and exchange handshakes within `timeout`.
    pub fn connect(gateway: SocketAddr, timeout: Duration) -> io::Result<Self> {
        let stream = TcpStream::connect_timeout(&gateway, timeout)?;
        Self::handshake(stream, timeout)
    }

    /// Exchange handshakes on an accepted or connected stream.
    pub fn handshake(mut stream: TcpStream, timeout: Duration) -> io::Result<Self> {
        let peer = stream.peer_addr()?;
        stream.set_nodelay(true)?;
        stream.write_all(HANDSHAKE)?;
        let deadline = Instant::now() + timeout;
        let mut got = [0u8; 12];
        let mut n = 0;
        while n < got.len() {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(io::Error::new(
                    io::ErrorKind::TimedOut,
                    "no cannelloni handshake from the peer",
                ));
            }
            stream.set_read_timeout(Some(left))?;
            match stream.read(&mut got[n..]) {
                Ok(0) => {
                    return Err(io::Error::new(
                        io::ErrorKind::UnexpectedEof,
                        "peer closed during the handshake",
                    ));
                }
                Ok(k) => n += k,
                Err(e) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut) => {}
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        if &got != HANDSHAKE {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!(
                    "peer sent {:?}, not the CANNELLONIv1 handshake",
                    String::from_utf8_lossy(&got)
                ),
            ));
        }
        Ok(CannelloniTcp { stream, peer })
    }

    /// The peer's address.
    pub fn peer(&self) -> SocketAddr {
        self.peer
    }

    /// Split without boxing (the emulator's use).
    pub fn into_halves(self) -> io::Result<(TcpReader, TcpWriter)> {
        let r = self.stream.try_clone()?;
        r.set_read_timeout(Some(Duration::from_millis(50)))?;
        // A peer that stops reading fails the link instead of blocking.
        self.stream.set_write_timeout(Some(Duration::from_secs(1)))?;
        Ok((
            TcpReader {
                stream: r,
                decoder: StreamDecoder::negotiated(),
                buf: [0; 4096],
                have: 0,
                skipped: 0,
            },
            TcpWriter {
                stream: self.stream,
                buf: Vec::with_capacity(64 * MAX_ENCODED_CLASSIC),
            },
        ))
    }
}

impl CanTransport for CannelloniTcp {
    fn describe(&self) -> String {
        format!("cannelloni tcp://{}", self.peer)
    }
    fn split(self: Box<Self>) -> io::Result<(Box<dyn CanReader>, Box<dyn CanWriter>)> {
        let (r, w) = self.into_halves()?;
        Ok((Box::new(r), Box::new(w)))
    }
}

/// Receiving half.
#[derive(Debug)]
pub struct TcpReader {
    stream: TcpStream,
    decoder: StreamDecoder,
    buf: [u8; 4096],
    have: usize,
    /// Extended, error and FD frames skipped.
    pub skipped: u64,
}

impl CanReader for TcpReader {
    fn read(&mut self, out: &mut dyn FnMut(CanFrame)) -> io::Result<usize> {
        let n = match self.stream.read(&mut self.buf[self.have..]) {
            Ok(0) => {
                return Err(io::Error::new(
                    io::ErrorKind::UnexpectedEof,
                    "gateway closed the connection",
                ));
            }
            Ok(n) => n,
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted
                ) =>
            {
                return Ok(0);
            }
            Err(e) => return Err(e),
        };
        let input = &self.buf[..self.have + n];
        let mut pos = 0;
        let mut frames = 0;
        while pos < input.len() {
            let fed = self.decoder.feed(&input[pos..]);
            pos += fed.consumed;
            match fed.outcome {
                StreamOutcome::Incomplete => break,
                StreamOutcome::Item(Item::Frame(f)) => {
                    frames += 1;
                    out(f);
                }
                StreamOutcome::Item(Item::Skipped { .. }) | StreamOutcome::Handshake => self.skipped += 1,
                StreamOutcome::Error(e) => {
                    return Err(io::Error::new(
                        io::ErrorKind::InvalidData,
                        format!("cannelloni stream: {e}"),
                    ));
                }
                StreamOutcome::Failed => {
                    return Err(io::Error::new(io::ErrorKind::InvalidData, "cannelloni stream failed"));
                }
            }
            if fed.consumed == 0 {
                break;
            }
        }
        // The decoder buffers partial frames itself.
        self.have = 0;
        Ok(frames)
    }
}

/// Sending half.
#[derive(Debug)]
pub struct TcpWriter {
    stream: TcpStream,
    buf: Vec<u8>,
}

impl CanWriter for TcpWriter {
    fn write(&mut self, frames: &[CanFrame]) -> io::Result<()> {
        self.buf.clear();
        let mut one = [0u8; MAX_ENCODED_CLASSIC];
        for f in frames {
            let n = cannelloni::encode_frame(f, &mut one)
                .map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e.to_string()))?;
            self.buf.extend_from_slice(&one[..n]);
        }
        self.stream.write_all(&self.buf)
    }
}

impl TcpWriter {
    /// Shut the connection down (both directions).
    pub fn shutdown(&self) {
        let _ = self.stream.shutdown(std::net::Shutdown::Both);
    }
}
