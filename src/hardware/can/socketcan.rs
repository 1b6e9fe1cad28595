//! Linux SocketCAN through the `socketcan` crate, for a CAN adapter on the
//! lab PC. The interface's bit rate is checked and set before it is opened
//! ([`super::bitrate`]). Kernels without AF_CAN
//! (some CI machines) fail at socket creation with EAFNOSUPPORT; without
//! the interface, with ENODEV.

use super::{CanReader, CanTransport, CanWriter};
use ::socketcan::{CanSocket, EmbeddedFrame, Frame, Socket, StandardId};
use firmware_protocol::can::CanFrame;
use std::io;
use std::sync::Arc;
use std::time::Duration;

/// A raw CAN socket bound to one interface.
#[derive(Debug)]
pub struct SocketCan {
    socket: Arc<CanSocket>,
    interface: String,
}

/// Whether an error means the kernel has no CAN support or no such
/// interface (as opposed to a real failure).
pub fn is_unavailable(e: &io::Error) -> bool {
    matches!(
        e.raw_os_error(),
        Some(libc::EAFNOSUPPORT) | Some(libc::ENODEV) | Some(libc::EPROTONOSUPPORT) | Some(libc::ENXIO)
    )
}

impl SocketCan {
    /// Open `interface` (e.g. `can0`).
    pub fn open(interface: &str) -> io::Result<Self> {
        let socket = CanSocket::open(interface)?;
        socket.set_read_timeout(Duration::from_millis(50))?;
        Ok(SocketCan {
            socket: Arc::new(socket),
            interface: interface.to_string(),
        })
    }

    /// Open a raw CAN socket bound to all interfaces (ifindex 0): the check
    /// of whether the kernel has AF_CAN at all.
    pub fn probe() -> io::Result<()> {
        CanSocket::open_addr(&::socketcan::CanAddr::new(0)).map(|_| ())
    }
}

fn to_socketcan(f: &CanFrame) -> io::Result<::socketcan::CanFrame> {
    let bad = || {
        io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("CAN id 0x{:x} not representable", f.id),
        )
    };
    let id = StandardId::new(f.id).ok_or_else(bad)?;
    let frame = if f.rtr {
        ::socketcan::CanFrame::new_remote(id, f.len as usize)
    } else {
        ::socketcan::CanFrame::new(id, f.data())
    };
    frame.ok_or_else(bad)
}

fn from_socketcan(f: &::socketcan::CanFrame) -> Option<CanFrame> {
    if f.is_extended() {
        return None;
    }
    let id = (f.raw_id() & 0x7FF) as u16;
    match f {
        ::socketcan::CanFrame::Data(d) => CanFrame::new(id, d.data()).ok(),
        ::socketcan::CanFrame::Remote(r) => CanFrame::remote(id, r.dlc() as u8).ok(),
        ::socketcan::CanFrame::Error(_) => None,
    }
}

impl CanTransport for SocketCan {
    fn describe(&self) -> String {
        format!("socketcan {}", self.interface)
    }
    fn split(self: Box<Self>) -> io::Result<(Box<dyn CanReader>, Box<dyn CanWriter>)> {
        Ok((
            Box::new(SocketCanHalf(self.socket.clone())),
            Box::new(SocketCanHalf(self.socket)),
        ))
    }
}

struct SocketCanHalf(Arc<CanSocket>);

impl CanReader for SocketCanHalf {
    fn read(&mut self, out: &mut dyn FnMut(CanFrame)) -> io::Result<usize> {
        match self.0.read_frame() {
            Ok(f) => Ok(from_socketcan(&f).map(out).map_or(0, |_| 1)),
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted
                ) =>
            {
                Ok(0)
            }
            Err(e) => Err(e),
        }
    }
}

impl CanWriter for SocketCanHalf {
    fn write(&mut self, frames: &[CanFrame]) -> io::Result<()> {
        for f in frames {
            self.0.write_frame_insist(&to_socketcan(f)?)?;
        }
        Ok(())
    }
}
