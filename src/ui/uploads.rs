//! What the editor hands the viewport after each edit, without blocking the window. A large
//! scene's grid of pruned programs (2 s for the molecule) is built on a thread, and the
//! upload of the code it would have without a grid (the looped interpreter, which needs
//! none) is shown meanwhile; that pipeline depends only on the set of node kinds, so it is
//! often built already. Final pipelines compile in the background (`gpu::Warmer`).

use crate::compile::Program;
use crate::compile::wgsl::Code;
use crate::gpu::SceneUpload;
use crate::scene::Scene;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, channel};

/// A grid to build: the edit's number, its scene and program.
type Job = Box<(u64, Scene, Program)>;
/// The grid thread's inbox and outbox.
type Worker = (Sender<Job>, Receiver<(u64, SceneUpload)>);

pub struct Uploads {
    /// What the viewport applies: the final upload, or while that is being built the
    /// quick one.
    pub current: Arc<SceneUpload>,
    /// While a grid is (or was) built on a thread: the upload shown until it is there.
    pub quick: Option<Arc<SceneUpload>>,
    /// Changes whenever `current` does.
    pub generation: u64,
    /// The edit whose grid is awaited, if any.
    awaited: Option<u64>,
    /// The grid thread (started by the first scene that needs it): it builds only the
    /// newest job it has, so a slider dragged over a large scene queues no backlog.
    worker: Option<Worker>,
}

impl Uploads {
    pub fn new(scene: &Scene, prog: &Program) -> Uploads {
        // The code a scene gets without a grid: final for most, shown first for the rest.
        let unpruned = Arc::new(SceneUpload::with_code(
            scene,
            prog,
            Code::unpruned(prog, true),
        ));
        let mut u = Uploads {
            current: unpruned.clone(),
            quick: None,
            generation: 1,
            awaited: None,
            worker: None,
        };
        if Code::for_program(prog) == Code::Pruned {
            u.await_grid(scene, prog, unpruned);
        }
        u
    }

    /// The scene changed (`prog` is its program).
    pub fn update(&mut self, scene: &Scene, prog: &Program) {
        self.generation += 1;
        self.awaited = None;
        let code = Code::for_program(prog);
        if code == Code::Pruned {
            let quick = SceneUpload::with_code(scene, prog, Code::unpruned(prog, true));
            self.await_grid(scene, prog, Arc::new(quick));
        } else {
            self.current = Arc::new(SceneUpload::with_code(scene, prog, code));
            self.quick = None;
        }
    }

    /// Shows `quick` while the grid of this generation's scene is built on the thread.
    fn await_grid(&mut self, scene: &Scene, prog: &Program, quick: Arc<SceneUpload>) {
        let job = Box::new((self.generation, scene.clone(), prog.clone()));
        if let Some(Ok(())) = self.worker().map(|tx| tx.send(job)) {
            self.awaited = Some(self.generation);
            self.current = quick.clone();
            self.quick = Some(quick);
        } else {
            // No thread: build it here.
            self.current = Arc::new(SceneUpload::with_code(scene, prog, Code::Pruned));
            self.quick = None;
        }
    }

    fn worker(&mut self) -> Option<&Sender<Job>> {
        if self.worker.is_none() {
            let (jobs, inbox) = channel::<Job>();
            let (outbox, done) = channel();
            std::thread::Builder::new()
                .name("zeno grid".into())
                .spawn(move || {
                    while let Ok(mut job) = inbox.recv() {
                        // Only the newest edit matters.
                        while let Ok(newer) = inbox.try_recv() {
                            job = newer;
                        }
                        let (id, scene, prog) = *job;
                        let up = SceneUpload::with_code(&scene, &prog, Code::Pruned);
                        if outbox.send((id, up)).is_err() {
                            return;
                        }
                    }
                })
                .ok()?;
            self.worker = Some((jobs, done));
        }
        self.worker.as_ref().map(|(tx, _)| tx)
    }

    /// Takes the awaited grid once the thread has built it: true when `current` changed.
    pub fn poll(&mut self) -> bool {
        let (Some(want), Some((_, done))) = (self.awaited, &self.worker) else {
            return false;
        };
        let mut changed = false;
        while let Ok((id, up)) = done.try_recv() {
            if id == want {
                self.current = Arc::new(up);
                self.awaited = None;
                self.generation += 1;
                changed = true;
            }
        }
        changed
    }

    /// Whether a grid is still being built.
    pub fn building(&self) -> bool {
        self.awaited.is_some()
    }
}
