//! Pipelines built off the editor's thread. A structural edit needs a new pipeline, and
//! lavapipe compiles one only at its first dispatch (1-2.5 s for the assets): done on the
//! UI thread, that froze the window. A [`Warmer`] owns a [`Renderer::twin`] on a thread of
//! its own, builds and runs each requested scene's pipelines there, and hands them to the
//! editor's renderer ([`Renderer::adopt`]), which meanwhile keeps drawing what it has.

use super::renderer::{Pipelines, Renderer, SceneUpload};
use std::collections::HashSet;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};

type Built = (u64, Result<Arc<Pipelines>, String>);

pub struct Warmer {
    jobs: Sender<Arc<SceneUpload>>,
    /// Behind a lock only because callback resources must be `Sync`.
    done: Mutex<Receiver<Built>>,
    /// Topologies requested and not yet back.
    pending: HashSet<u64>,
    /// Topologies whose build failed: the editor's renderer builds those itself, to keep
    /// the error and the last good pipeline as it always does.
    failed: HashSet<u64>,
}

impl Warmer {
    /// A warmer building for `r`'s device and layouts.
    pub fn new(r: &Renderer) -> Warmer {
        let mut twin = r.twin();
        let (jobs, inbox) = channel::<Arc<SceneUpload>>();
        let (outbox, done) = channel();
        std::thread::Builder::new()
            .name("zeno pipelines".into())
            .spawn(move || {
                while let Ok(up) = inbox.recv() {
                    let built = twin.warm(&up);
                    if outbox.send((up.shader.topology_hash, built)).is_err() {
                        return;
                    }
                }
            })
            .expect("spawn the pipeline thread");
        Warmer {
            jobs,
            done: Mutex::new(done),
            pending: HashSet::new(),
            failed: HashSet::new(),
        }
    }

    /// Asks for `up`'s pipelines unless they are on their way.
    pub fn request(&mut self, up: &Arc<SceneUpload>) {
        let hash = up.shader.topology_hash;
        if self.pending.insert(hash) && self.jobs.send(up.clone()).is_err() {
            // The thread is gone: the editor's renderer will build it itself.
            self.pending.remove(&hash);
            self.failed.insert(hash);
        }
    }

    /// Hands the pipelines built since the last call to `r`.
    pub fn poll(&mut self, r: &mut Renderer) {
        let built: Vec<Built> = match self.done.lock() {
            Ok(rx) => rx.try_iter().collect(),
            Err(_) => Vec::new(),
        };
        for (hash, built) in built {
            self.pending.remove(&hash);
            match built {
                Ok(p) => r.adopt(hash, p),
                Err(_) => {
                    self.failed.insert(hash);
                }
            }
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
}
