//! systemd's notification protocol (sd_notify(3)): datagrams such as `READY=1` and
//! `WATCHDOG=1` to the socket named by `NOTIFY_SOCKET` (a path, or `@name` for the abstract
//! namespace); `WATCHDOG_USEC` gives the watchdog period.

use std::os::linux::net::SocketAddrExt;
use std::os::unix::net::{SocketAddr, UnixDatagram};

pub struct Notifier {
    socket: UnixDatagram,
    address: SocketAddr,
    /// Interval the service manager expects WATCHDOG=1 within (us), if it set one.
    watchdog_usec: Option<u64>,
}

impl Notifier {
    /// From the environment; `None` when not started by a service manager.
    pub fn from_env() -> Option<Notifier> {
        let path = std::env::var_os("NOTIFY_SOCKET")?;
        let path = path.to_str()?;
        let address = match path.strip_prefix('@') {
            Some(name) => SocketAddr::from_abstract_name(name.as_bytes()).ok()?,
            None => SocketAddr::from_pathname(path).ok()?,
        };
        let socket = UnixDatagram::unbound().ok()?;
        socket.set_nonblocking(true).ok()?;
        let watchdog_usec =
            std::env::var("WATCHDOG_USEC").ok().and_then(|v| v.parse::<u64>().ok()).filter(|&us| us > 0);
        Some(Notifier { socket, address, watchdog_usec })
    }

    pub fn watchdog_usec(&self) -> Option<u64> {
        self.watchdog_usec
    }

    /// Send one state line; a full or absent manager socket is not the loop's problem.
    pub fn notify(&self, state: &str) -> bool {
        self.socket.send_to_addr(state.as_bytes(), &self.address).is_ok()
    }

    /// `STATUS=` and `words`, what `systemctl status` shows, cut to 120 bytes at a character
    /// boundary; assembled on the stack, so the control loop may say it.
    pub fn status(&self, words: &str) -> bool {
        const PREFIX: &[u8] = b"STATUS=";
        let mut line = [0u8; 127];
        let mut n = words.len().min(line.len() - PREFIX.len());
        while !words.is_char_boundary(n) {
            n -= 1;
        }
        let (head, tail) = line.split_at_mut(PREFIX.len());
        head.copy_from_slice(PREFIX);
        let (Some(dst), Some(src)) = (tail.get_mut(..n), words.as_bytes().get(..n)) else { return false };
        dst.copy_from_slice(src);
        let Some(datagram) = line.get(..PREFIX.len() + n) else { return false };
        self.socket.send_to_addr(datagram, &self.address).is_ok()
    }
}
