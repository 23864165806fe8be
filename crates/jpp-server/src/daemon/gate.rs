//! Admission against shutdown: the daemon's queues take a job only while
//! the gate is open, and closing it waits for admissions in progress.
//!
//! Without it a query's callback could check "not stopping", the daemon
//! stop, every worker find the queue empty and leave, and the callback then
//! queue its job behind them: a request that nobody answered until the Zenoh
//! session closed. With it, every job sent was sent before the gate closed,
//! so a worker that sees the gate closed and then finds the queue empty has
//! seen every job there will ever be.

use std::sync::{PoisonError, RwLock, RwLockReadGuard};
use std::time::Duration;

/// Open until [`Gate::close`]; see the module doc.
#[derive(Debug, Default)]
pub(super) struct Gate(RwLock<bool>);

/// Held while a job is admitted: the gate cannot close meanwhile.
pub(super) type Pass<'a> = RwLockReadGuard<'a, bool>;

impl Gate {
    /// A pass while the gate is open, `None` once it is closed. Hold it
    /// while sending the job, and drop it before anything slow.
    pub(super) fn enter(&self) -> Option<Pass<'_>> {
        let open = self.0.read().unwrap_or_else(PoisonError::into_inner);
        (!*open).then_some(open)
    }

    /// Closes the gate, once every pass handed out has been dropped.
    pub(super) fn close(&self) {
        *self.0.write().unwrap_or_else(PoisonError::into_inner) = true;
    }

    pub(super) fn is_closed(&self) -> bool {
        *self.0.read().unwrap_or_else(PoisonError::into_inner)
    }

    /// The next job of `rx`, waiting while the gate is open; `None` once it
    /// is closed and the queue is empty. (The channel itself may never
    /// disconnect: Zenoh can hold a withdrawn queryable's callback, and with
    /// it a sender, until the session closes.)
    pub(super) fn next<T>(&self, rx: &flume::Receiver<T>) -> Option<T> {
        self.next_of(|| rx.recv_timeout(Duration::from_millis(50)), || rx.try_recv().ok())
    }

    /// [`next`](Self::next) with its two ways of receiving: `wait` (a
    /// while) and `look` (at once).
    fn next_of<T>(
        &self,
        mut wait: impl FnMut() -> Result<T, flume::RecvTimeoutError>,
        look: impl FnOnce() -> Option<T>,
    ) -> Option<T> {
        loop {
            match wait() {
                Ok(job) => return Some(job),
                Err(flume::RecvTimeoutError::Timeout) if !self.is_closed() => {}
                // Closed: any job sent after the wait above timed out was
                // sent before the close we have just seen, so one more look
                // finds it.
                Err(_) => return look(),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};

    use super::*;

    #[test]
    fn a_closed_gate_admits_nothing() {
        let gate = Gate::default();
        assert!(!gate.is_closed());
        drop(gate.enter().expect("an open gate gives a pass"));
        gate.close();
        assert!(gate.is_closed());
        assert!(gate.enter().is_none());
    }

    #[test]
    fn close_waits_for_the_passes_held() {
        let gate = Arc::new(Gate::default());
        let pass = gate.enter().unwrap();
        let closed = Arc::new(AtomicBool::new(false));
        let closer = {
            let (gate, closed) = (gate.clone(), closed.clone());
            std::thread::spawn(move || {
                gate.close();
                closed.store(true, Ordering::SeqCst);
            })
        };
        // A gate that did not wait would be closed by now.
        std::thread::sleep(Duration::from_millis(200));
        assert!(!closed.load(Ordering::SeqCst), "the gate closed while a pass was held");
        drop(pass);
        closer.join().unwrap();
        assert!(closed.load(Ordering::SeqCst) && gate.is_closed());
    }

    #[test]
    fn next_hands_out_what_was_queued_before_the_close_then_none() {
        let gate = Gate::default();
        let (tx, rx) = flume::unbounded();
        for job in [1, 2] {
            let _pass = gate.enter().unwrap();
            tx.send(job).unwrap();
        }
        gate.close();
        // The sender is still alive (as Zenoh may keep it): the gate, not a
        // disconnect, ends the loop.
        assert_eq!(gate.next(&rx), Some(1));
        assert_eq!(gate.next(&rx), Some(2));
        assert_eq!(gate.next(&rx), None);
        drop(tx);
    }

    /// The race itself, staged: the wait times out on an empty queue, and
    /// before the worker looks at the gate a callback queues a job under a
    /// pass and the daemon closes it. The worker must still get the job.
    #[test]
    fn a_job_queued_between_a_timeout_and_the_close_is_not_lost() {
        let gate = Gate::default();
        let (tx, rx) = flume::unbounded();
        let mut waits = 0;
        let wait = || {
            waits += 1;
            let timed_out = rx.recv_timeout(Duration::from_millis(1));
            if waits == 1 {
                let pass = gate.enter().unwrap();
                tx.send(9).unwrap();
                drop(pass);
                gate.close();
            }
            timed_out
        };
        assert_eq!(gate.next_of(wait, || rx.try_recv().ok()), Some(9));
        assert_eq!(gate.next(&rx), None);
    }

    #[test]
    fn next_waits_while_the_gate_is_open() {
        let gate = Arc::new(Gate::default());
        let (tx, rx) = flume::unbounded();
        let sender = {
            let gate = gate.clone();
            std::thread::spawn(move || {
                // Later than several of next's 50 ms looks.
                std::thread::sleep(Duration::from_millis(300));
                let pass = gate.enter().unwrap();
                tx.send(7).unwrap();
                drop(pass);
                gate.close();
            })
        };
        assert_eq!(gate.next(&rx), Some(7));
        sender.join().unwrap();
        assert_eq!(gate.next(&rx), None);
    }
}
