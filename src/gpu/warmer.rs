//! Pipelines built off the editor's thread. A structural edit needs a new pipeline, and
//! lavapipe compiles one only at its first dispatch (1.6-2.6 s for the assets): done on the
//! UI thread, that froze the window. A [`Warmer`] owns a renderer on a thread of its own,
//! builds and runs each requested scene's pipelines there, while the editor's renderer
//! keeps drawing what it has.
//!
//! - [`Warmer::new`]: a [`Renderer::twin`] on the editor's device, whose pipelines the
//!   editor's renderer adopts ([`Renderer::adopt`]): the whole compile leaves the UI thread.
//! - [`Warmer::on_device`]: a renderer on a device of its own. Lavapipe runs each device's
//!   work, its lazy compiles included, on one queue thread, so a twin's compile held up the
//!   editor's frames as much as compiling there did; on a second device the editor goes on
//!   drawing, and once the compile is done its own build finds the driver's shader cache
//!   filled (measured: 250-320 ms instead of 2.1-2.5 s, with Mesa's cache on, as it is by
//!   default). Pipelines do not move between devices: the warmer only reports the scene
//!   *primed*.

use super::GpuContext;
use super::renderer::{Pipelines, Renderer, SceneUpload};
use std::collections::HashSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, TryRecvError, channel};
use std::sync::{Arc, Mutex};

/// A topology's pipelines (`None` from a warmer on another device), or the build's error.
type Built = (u64, Result<Option<Arc<Pipelines>>, String>);

pub struct Warmer {
    /// `None` once dropped: closing it ends the thread.
    jobs: Option<Sender<Arc<SceneUpload>>>,
    /// Joined on drop, after `stop`: a process must not exit while the driver compiles on
    /// another thread (lavapipe's LLVM crashed at exit when a test ended mid-compile).
    thread: Option<std::thread::JoinHandle<()>>,
    stop: Arc<AtomicBool>,
    /// Behind a lock only because callback resources must be `Sync`.
    done: Mutex<Receiver<Built>>,
    /// Topologies requested and not yet back.
    pending: HashSet<u64>,
    /// Topologies whose build failed: the editor's renderer builds those itself, to keep
    /// the error and the last good pipeline as it always does.
    failed: HashSet<u64>,
    /// Topologies built on the warmer's own device: the editor's renderer builds them
    /// itself, from the driver's cache.
    primed: HashSet<u64>,
}

impl Warmer {
    /// A warmer building for `r`'s device and layouts.
    pub fn new(r: &Renderer) -> Warmer {
        Warmer::spawn(r.twin(), true)
    }

    /// A warmer on a device of its own (see the module's notes).
    pub fn on_device(ctx: &GpuContext) -> Warmer {
        Warmer::spawn(Renderer::new(ctx), false)
    }

    fn spawn(mut twin: Renderer, adoptable: bool) -> Warmer {
        let (jobs, inbox) = channel::<Arc<SceneUpload>>();
        let (outbox, done) = channel();
        let stop = Arc::new(AtomicBool::new(false));
        let halt = stop.clone();
        // A thread that cannot start drops the inbox: every request then fails over to the
        // caller's own build.
        let thread = std::thread::Builder::new()
            .name("zeno pipelines".into())
            .spawn(move || {
                while let Ok(up) = inbox.recv() {
                    if halt.load(Ordering::Relaxed) {
                        return;
                    }
                    let built = twin.warm(&up).map(|p| adoptable.then_some(p));
                    if !adoptable {
                        twin.drop_pipelines();
                    }
                    if outbox.send((up.shader.topology_hash, built)).is_err() {
                        return;
                    }
                }
            })
            .ok();
        Warmer {
            jobs: Some(jobs),
            thread,
            stop,
            done: Mutex::new(done),
            pending: HashSet::new(),
            failed: HashSet::new(),
            primed: HashSet::new(),
        }
    }

    /// Asks for `up`'s pipelines unless they are on their way or settled.
    pub fn request(&mut self, up: &Arc<SceneUpload>) {
        let hash = up.shader.topology_hash;
        if self.settled(hash) {
            return;
        }
        let sent =
            |jobs: &Option<Sender<_>>| jobs.as_ref().is_some_and(|j| j.send(up.clone()).is_ok());
        if self.pending.insert(hash) && !sent(&self.jobs) {
            // The thread is gone: the editor's renderer will build it itself.
            self.pending.remove(&hash);
            self.failed.insert(hash);
        }
    }

    /// Hands the pipelines built since the last call to `r`.
    pub fn poll(&mut self, r: &mut Renderer) {
        let (built, gone) = match self.done.lock() {
            Ok(rx) => {
                let mut built = Vec::new();
                let gone = loop {
                    match rx.try_recv() {
                        Ok(b) => built.push(b),
                        Err(TryRecvError::Empty) => break false,
                        Err(TryRecvError::Disconnected) => break true,
                    }
                };
                (built, gone)
            }
            Err(_) => (Vec::new(), true),
        };
        for (hash, built) in built {
            self.pending.remove(&hash);
            match built {
                Ok(Some(p)) => r.adopt(hash, p),
                Ok(None) => {
                    self.primed.insert(hash);
                }
                Err(_) => {
                    self.failed.insert(hash);
                }
            }
        }
        if gone {
            // The thread died (a driver panic): nothing pending will come back.
            self.failed.extend(self.pending.drain());
        }
    }

    /// Whether the pipelines of `hash` are being built.
    pub fn is_pending(&self, hash: u64) -> bool {
        self.pending.contains(&hash)
    }

    /// Whether building `hash` here failed (the caller builds it, and reports the error).
    pub fn failed(&self, hash: u64) -> bool {
        self.failed.contains(&hash)
    }

    /// Whether the caller should now build `hash` itself: its build failed here, or it
    /// was built on this warmer's own device.
    pub fn settled(&self, hash: u64) -> bool {
        self.failed.contains(&hash) || self.primed.contains(&hash)
    }
}

impl Drop for Warmer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        self.jobs = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
