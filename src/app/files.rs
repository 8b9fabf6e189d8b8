//! File reads and writes off the UI thread: opening a dataset folder or an `eval` output folder
//! (a walk over every file), and every export. Each job runs on its own thread and hands its
//! result back through a channel that [`Files::poll`] drains; the frame never waits on a disk.
//! Cancelling forgets the jobs in flight: a folder walk finishes in the background and changes
//! nothing; an export that already started writes its file (atomically) but is not reported.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Arc;

use super::dataset::Browser;

/// What a file job gives back.
pub enum Done {
    /// A dataset (or one dataset of an `eval` folder) opened for the browser.
    Dataset(crate::Result<Browser>),
    /// A file written (an export).
    Written(PathBuf, crate::Result<()>),
}

/// The file jobs of the app.
pub struct Files {
    tx: Sender<(u64, Done)>,
    rx: Receiver<(u64, Done)>,
    /// The jobs in flight, by id: what each does (the status line says it).
    busy: BTreeMap<u64, String>,
    next: u64,
    wake: Arc<dyn Fn() + Send + Sync>,
}

impl Files {
    /// No jobs yet; `wake` is called whenever one finishes.
    pub fn new(wake: Arc<dyn Fn() + Send + Sync>) -> Files {
        let (tx, rx) = channel();
        Files {
            tx,
            rx,
            busy: BTreeMap::new(),
            next: 0,
            wake,
        }
    }

    /// Starts `job` on a thread of its own; `what` names it while it runs.
    pub fn start(&mut self, what: String, job: impl FnOnce() -> Done + Send + 'static) {
        self.next += 1;
        let id = self.next;
        self.busy.insert(id, what);
        let (tx, wake) = (self.tx.clone(), self.wake.clone());
        let spawned = std::thread::Builder::new()
            .name("superdense-files".into())
            .spawn(move || {
                // A panic in a job is an internal error of that job, not of the app.
                let done = std::panic::catch_unwind(std::panic::AssertUnwindSafe(job))
                    .unwrap_or_else(|_| {
                        Done::Written(
                            PathBuf::new(),
                            Err(crate::Error::internal("a file job", "it panicked")),
                        )
                    });
                let _ = tx.send((id, done));
                wake();
            });
        if let Err(e) = spawned {
            self.busy.remove(&id);
            let _ = self.tx.send((
                id,
                Done::Written(PathBuf::new(), Err(crate::Error::internal("a file job", e))),
            ));
        }
    }

    /// What the oldest job in flight does, if one is.
    pub fn busy(&self) -> Option<&str> {
        self.busy.values().next().map(String::as_str)
    }

    /// How many jobs are in flight.
    pub fn in_flight(&self) -> usize {
        self.busy.len()
    }

    /// Forgets every job in flight: their results will be dropped.
    pub fn cancel(&mut self) {
        self.busy.clear();
    }

    /// The results of the jobs that finished and were not cancelled.
    pub fn poll(&mut self) -> Vec<Done> {
        let mut out = Vec::new();
        while let Ok((id, done)) = self.rx.try_recv() {
            if self.busy.remove(&id).is_some() {
                out.push(done);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    fn settle(f: &mut Files) -> Vec<Done> {
        let start = Instant::now();
        let mut out = Vec::new();
        while f.in_flight() > 0 {
            assert!(start.elapsed() < Duration::from_secs(10), "a job hangs");
            out.extend(f.poll());
            std::thread::sleep(Duration::from_millis(5));
        }
        out
    }

    #[test]
    fn jobs_run_off_the_calling_thread_and_cancelled_ones_are_dropped() {
        let mut f = Files::new(Arc::new(|| {}));
        let caller = std::thread::current().id();
        let (tx, rx) = channel();
        f.start("first".into(), move || {
            let _ = tx.send(std::thread::current().id());
            Done::Written(PathBuf::from("a"), Ok(()))
        });
        assert_eq!(f.busy(), Some("first"));
        let done = settle(&mut f);
        assert!(matches!(&done[..], [Done::Written(p, Ok(()))] if p == &PathBuf::from("a")));
        assert_ne!(rx.recv().ok(), Some(caller));
        // A cancelled job's result never arrives; a panicking one is an internal error.
        let (go, wait) = channel::<()>();
        f.start("slow".into(), move || {
            let _ = wait.recv();
            Done::Written(PathBuf::from("b"), Ok(()))
        });
        f.cancel();
        assert_eq!(f.busy(), None);
        let _ = go.send(());
        std::thread::sleep(Duration::from_millis(50));
        assert!(f.poll().is_empty());
        f.start("boom".into(), || panic!("boom"));
        let done = settle(&mut f);
        assert!(matches!(&done[..], [Done::Written(_, Err(e))] if e.is_internal()));
    }
}
