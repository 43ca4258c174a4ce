//! Waiting on an iceoryx2 event service with a precise timeout.
//!
//! iceoryx2's IPC listener is a Unix datagram socket, and [`Listener::timed_wait`] sets its timeout with
//! `SO_RCVTIMEO`, which Linux keeps in jiffies: a 50 us or 1 ms timeout sleeps 8 ms on a `HZ=250` kernel
//! (measured on the development machine). The daemon's fallback cycle and timers need better, so
//! [`EventWaiter`] waits with `select(2)` on the listener's file descriptor (microsecond timeout,
//! through iceoryx2's own `FileDescriptorSet`) and then drains the listener without blocking. Neither
//! step allocates.

use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2_bb_posix::file_descriptor_set::{FileDescriptorSet, FileDescriptorSetWaitError, FileEvent};

use super::{ServeError, ipc_err};

/// The [`Listener`]s of one or more event services and a `select(2)` set holding their file descriptors.
///
/// The daemon waits on one (its input's); `skelfilt record` on two (the input's and the output's), so that
/// it wakes for a raw frame from a notifying publisher and for each burst of refined frames.
pub struct EventWaiter {
    // Declared first, dropped first: the set never outlives the descriptors it names.
    fd_set: FileDescriptorSet,
    listeners: Vec<Listener<ipc::Service>>,
}

impl core::fmt::Debug for EventWaiter {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let ids: Vec<_> = self.listeners.iter().map(Listener::id).collect();
        f.debug_struct("EventWaiter")
            .field("listeners", &ids)
            .finish_non_exhaustive()
    }
}

impl EventWaiter {
    /// Waits on `listener`.
    ///
    /// # Errors
    /// [`ServeError::Ipc`] if its file descriptor cannot be added to a `select` set (above `FD_SETSIZE`).
    pub fn new(listener: Listener<ipc::Service>) -> Result<Self, ServeError> {
        Self::with_listeners(vec![listener])
    }

    /// Waits on all of `listeners` at once (a notification on any of them ends the wait).
    ///
    /// # Errors
    /// [`ServeError::Ipc`] if a file descriptor cannot be added to a `select` set (above `FD_SETSIZE`).
    pub fn with_listeners(listeners: Vec<Listener<ipc::Service>>) -> Result<Self, ServeError> {
        let fd_set = FileDescriptorSet::new();
        for listener in &listeners {
            let guard = fd_set
                .add(listener)
                .map_err(|e| ipc_err("add the event listener to a select set", &e))?;
            // The guard would remove the descriptor from the set when dropped; the set and the listeners
            // live and die together in `Self`, so each descriptor stays registered for the set's whole
            // life (moving a listener into `Self` does not change its descriptor).
            core::mem::forget(guard);
        }
        Ok(Self { fd_set, listeners })
    }

    /// Opens the event service `name` of `config` and creates a listener on it.
    ///
    /// # Errors
    /// [`ServeError`] if the service or the listener cannot be set up.
    pub fn open(
        node: &Node<ipc::Service>,
        config: &super::DaemonConfig,
        name: &str,
    ) -> Result<Self, ServeError> {
        Self::open_all(node, config, &[name])
    }

    /// Opens the event services `names` of `config` and creates one listener on each; [`EventWaiter::wait`]
    /// then wakes on a notification of any of them.
    ///
    /// # Errors
    /// [`ServeError`] if a service or a listener cannot be set up.
    pub fn open_all(
        node: &Node<ipc::Service>,
        config: &super::DaemonConfig,
        names: &[&str],
    ) -> Result<Self, ServeError> {
        let listeners = names
            .iter()
            .map(|name| {
                super::open_event_service(node, config, name)?
                    .listener_builder()
                    .create()
                    .map_err(|e| ipc_err(format!("create listener on event service `{name}`"), &e))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Self::with_listeners(listeners)
    }

    /// The listeners, in the order given.
    pub fn listeners(&self) -> &[Listener<ipc::Service>] {
        &self.listeners
    }

    /// Sleeps until a notification is pending on any listener or `timeout` has passed (a zero timeout only
    /// looks), then consumes every pending notification of every listener. Returns how many notifications
    /// were consumed: 0 after a timeout, or when a signal cut the wait short (the caller checks for
    /// SIGINT/SIGTERM with `node.wait(Duration::ZERO)`).
    ///
    /// ```text
    /// n = try_wait()            pending already (iceoryx2 skips the datagram when one is unread): no sleep
    /// select(fds, timeout)      sleep until a notifier's datagram arrives or the timeout
    /// n = try_wait()            consume it; also resets a "notified" state whose datagram was
    ///                           consumed by an earlier drain, so no later wake-up is skipped
    /// ```
    ///
    /// # Errors
    /// [`ServeError::Ipc`] if `select` or a listener fails.
    pub fn wait(&self, timeout: Duration) -> Result<u64, ServeError> {
        let drain = || {
            let mut n = 0;
            for listener in &self.listeners {
                n += listener
                    .try_wait(|_| {})
                    .map_err(|e| ipc_err("drain the event listener", &e))?;
            }
            Ok(n)
        };
        let pending = drain()?;
        if pending > 0 || timeout.is_zero() {
            return Ok(pending);
        }
        match self.fd_set.timed_wait(timeout, FileEvent::Read, |_| {}) {
            Ok(_) | Err(FileDescriptorSetWaitError::Interrupt) => drain(),
            Err(e) => Err(ipc_err("select on the event listener", &e)),
        }
    }
}
