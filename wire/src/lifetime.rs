//! Process lifetime: the processes of a run die with the coupler, however it ends.
//!
//! - Each child the coupler starts runs in a process group of its own and gets SIGKILL
//!   when the coupler dies (Linux's parent-death signal, set between fork and exec:
//!   [`own_group_dying_with_parent`]), so a SIGKILL to the coupler alone takes its
//!   children with it. A served process sets the same signal for itself
//!   ([`die_with_parent`]), so one started by a wrapper script dies with the wrapper.
//! - The coupler kills a child's whole group ([`kill_group`]): a wrapper's own children
//!   go with it.
//! - SIGTERM, SIGINT and SIGHUP to the coupler are caught ([`catch_termination`]): its
//!   waits see [`termination`] and end the run through the ordinary error path, which
//!   stops the children, removes the run's shared memory and finishes the MCAP log. A
//!   second signal ends the coupler at once (exit 128 + signal; the children still die
//!   by their parent-death signal).

use std::process::Command;
use std::sync::atomic::{AtomicI32, Ordering};

static SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    // only async-signal-safe work here: an atomic store, or _exit on the second signal
    if SIGNAL.swap(sig, Ordering::SeqCst) != 0 {
        unsafe { libc::_exit(128 + sig) };
    }
}

/// Catch SIGTERM, SIGINT and SIGHUP: the first is recorded for [`termination`], the
/// second exits at once. A signal the caller ignores (`nohup`'s SIGHUP, a background
/// job's SIGINT) stays ignored.
pub fn catch_termination() {
    for sig in [libc::SIGTERM, libc::SIGINT, libc::SIGHUP] {
        // SAFETY: sigaction with a null new action only reads the disposition; the
        // handler only touches an atomic and calls _exit
        unsafe {
            let mut old: libc::sigaction = std::mem::zeroed();
            if libc::sigaction(sig, std::ptr::null(), &mut old) == 0
                && old.sa_sigaction == libc::SIG_IGN
            {
                continue;
            }
            libc::signal(
                sig,
                on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t,
            );
        }
    }
}

/// The termination signal caught, if any: its number and name.
pub fn termination() -> Option<(i32, &'static str)> {
    match SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        libc::SIGTERM => Some((libc::SIGTERM, "SIGTERM")),
        libc::SIGINT => Some((libc::SIGINT, "SIGINT")),
        libc::SIGHUP => Some((libc::SIGHUP, "SIGHUP")),
        s => Some((s, "a signal")),
    }
}

/// Start `cmd` in a process group of its own, with SIGKILL as its parent-death signal
/// (and not at all if the parent is already gone).
pub fn own_group_dying_with_parent(cmd: &mut Command) -> &mut Command {
    use std::os::unix::process::CommandExt;
    // SAFETY: getpid before the fork; in the child only async-signal-safe calls
    let parent = unsafe { libc::getpid() };
    unsafe {
        cmd.pre_exec(move || {
            if libc::setpgid(0, 0) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            if libc::getppid() != parent {
                libc::_exit(1);
            }
            Ok(())
        })
    }
}

/// SIGKILL to the process group led by `pid` (a child started by
/// [`own_group_dying_with_parent`]) and to `pid` itself.
pub fn kill_group(pid: u32) {
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return;
    };
    // SAFETY: plain system calls; a group or process that is gone gives ESRCH
    unsafe {
        libc::killpg(pid, libc::SIGKILL);
        libc::kill(pid, libc::SIGKILL);
    }
}

/// This process gets SIGKILL when its parent dies (a served process under a wrapper).
pub fn die_with_parent() {
    // SAFETY: plain system calls
    unsafe {
        let parent = libc::getppid();
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
        // the parent died before the call: init adopted us
        if libc::getppid() != parent {
            libc::_exit(1);
        }
    }
}
