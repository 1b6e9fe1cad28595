//! The open-file limit (`RLIMIT_NOFILE`): raised from its soft value to the
//! hard one at start-up, so a burst of connections does not starve the
//! daemon of descriptors (a unit file or a shell may leave the soft limit
//! as low as 1024, or 128 in a test); the HTTP connection bound is then
//! clamped to what is left ([`crate::server::listen::ConnLimits::clamped`]).

#![allow(unsafe_code)]

/// The soft and hard open-file limits before and after a raise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NofileRaise {
    /// Soft limit found at start-up.
    pub soft_before: u64,
    /// Soft limit in force now (equal to `hard` when the raise worked).
    pub soft: u64,
    /// Hard limit (the ceiling an unprivileged process may raise to).
    pub hard: u64,
}

/// Why the limit could not be read or raised.
#[derive(Debug, thiserror::Error)]
pub enum FdLimitError {
    /// `getrlimit(RLIMIT_NOFILE)` failed.
    #[error("reading RLIMIT_NOFILE: {0}")]
    Read(std::io::Error),
    /// `setrlimit(RLIMIT_NOFILE)` refused the soft limit `soft`.
    #[error("raising the RLIMIT_NOFILE soft limit to {soft}: {source}")]
    Raise {
        /// The soft limit asked for.
        soft: u64,
        /// What the kernel said.
        source: std::io::Error,
    },
}

/// The current (soft, hard) open-file limits.
pub fn nofile() -> Result<(u64, u64), FdLimitError> {
    let mut rl = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes one `rlimit` through a valid pointer.
    let rc = unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut rl) };
    if rc != 0 {
        return Err(FdLimitError::Read(std::io::Error::last_os_error()));
    }
    Ok((rl.rlim_cur, rl.rlim_max))
}

/// Raise the soft open-file limit to the hard one (a no-op when they are
/// equal). `RLIM_INFINITY` as a hard limit is capped at 1 << 20, the
/// kernel's usual `nr_open`.
pub fn raise_nofile() -> Result<NofileRaise, FdLimitError> {
    let (soft_before, hard) = nofile()?;
    let target = if hard == libc::RLIM_INFINITY { 1 << 20 } else { hard };
    if soft_before >= target {
        return Ok(NofileRaise {
            soft_before,
            soft: soft_before,
            hard,
        });
    }
    let rl = libc::rlimit {
        rlim_cur: target,
        rlim_max: hard,
    };
    // SAFETY: setrlimit reads one `rlimit` through a valid pointer.
    let rc = unsafe { libc::setrlimit(libc::RLIMIT_NOFILE, &rl) };
    if rc != 0 {
        return Err(FdLimitError::Raise {
            soft: target,
            source: std::io::Error::last_os_error(),
        });
    }
    Ok(NofileRaise {
        soft_before,
        soft: target,
        hard,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_soft_limit_ends_at_the_hard_one() {
        let r = raise_nofile().unwrap();
        assert!(r.soft_before <= r.soft);
        let (soft, hard) = nofile().unwrap();
        assert_eq!(soft, r.soft);
        assert_eq!(hard, r.hard);
    }
}
