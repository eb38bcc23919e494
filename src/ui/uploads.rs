//! What the editor hands the viewport after each edit, without blocking the window.
//!
//! - Every edit also gets the scene's upload through the universal interpreter
//!   (`wgsl::universal`), whose one pipeline is built once: the viewport shows it at once
//!   after a structural edit while the scene's own pipeline compiles in the background
//!   (`gpu::Warmer`).
//! - A large scene's grid of pruned programs (2 s for the molecule) is built on a thread;
//!   until it is there, `current` is the universal upload (or, for the few scenes it cannot
//!   run, the looped interpreter's).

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
    /// The scene through the universal interpreter: shown until `current`'s pipeline is
    /// built (`None` for scenes whose frames nest deeper than it supports).
    pub quick: Option<Arc<SceneUpload>>,
    /// Changes whenever `current` does.
    pub generation: u64,
    /// The edit whose grid is awaited, if any.
    awaited: Option<u64>,
    /// The grid thread (started by the first scene that needs it): it builds only the
    /// newest job it has, so a slider dragged over a large scene queues no backlog.
    worker: Option<Worker>,
    /// Whether edits get the universal upload: not on a software adapter, where the
    /// interpreter is slower than waiting (lavapipe executes every case of every switch
    /// for every event, masked: 4.6 s for a 160x90 half-resolution pass of the default
    /// scene, against 45 ms with its own code; and its compile took 42 s).
    interpret: bool,
}

impl Uploads {
    /// The uploads of the first scene; `interpret`: whether edits get the universal upload.
    pub fn new(scene: &Scene, prog: &Program, interpret: bool) -> Uploads {
        let mut worker = None;
        let (current, quick, awaited) = plan(1, scene, prog, &mut worker, interpret);
        Uploads {
            current,
            quick,
            generation: 1,
            awaited,
            worker,
            interpret,
        }
    }

    /// Whether edits get the universal upload.
    pub fn interprets(&self) -> bool {
        self.interpret
    }

    /// The scene changed (`prog` is its program).
    pub fn update(&mut self, scene: &Scene, prog: &Program) {
        self.generation += 1;
        (self.current, self.quick, self.awaited) = plan(
            self.generation,
            scene,
            prog,
            &mut self.worker,
            self.interpret,
        );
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

/// The uploads of edit `generation`: (current, quick, the generation whose grid is
/// awaited). A pruned scene's grid goes to the thread, and the universal upload (or the
/// looped one) stands in until it is back.
fn plan(
    generation: u64,
    scene: &Scene,
    prog: &Program,
    slot: &mut Option<Worker>,
    interpret: bool,
) -> (Arc<SceneUpload>, Option<Arc<SceneUpload>>, Option<u64>) {
    let quick = interpret
        .then(|| SceneUpload::interpreted(scene, prog).map(Arc::new))
        .flatten();
    let code = Code::for_program(prog);
    if code != Code::Pruned {
        let current = Arc::new(SceneUpload::with_code(scene, prog, code));
        return (current, quick, None);
    }
    let job = Box::new((generation, scene.clone(), prog.clone()));
    if let Some(Ok(())) = worker(slot).map(|tx| tx.send(job)) {
        let stopgap = match &quick {
            Some(q) => q.clone(),
            None => Arc::new(SceneUpload::with_code(
                scene,
                prog,
                Code::unpruned(prog, true),
            )),
        };
        (stopgap, quick, Some(generation))
    } else {
        // No thread: build it here.
        let current = Arc::new(SceneUpload::with_code(scene, prog, Code::Pruned));
        (current, quick, None)
    }
}

/// The grid thread's inbox, the thread started on first use.
fn worker(slot: &mut Option<Worker>) -> Option<&Sender<Job>> {
    if slot.is_none() {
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
        *slot = Some((jobs, done));
    }
    slot.as_ref().map(|(tx, _)| tx)
}
