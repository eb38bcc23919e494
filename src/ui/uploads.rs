//! What the editor hands the viewport after each edit, without blocking the window. A large
//! scene's grid of pruned programs (2 s for the molecule) is built on a thread, and the
//! looped interpreter's upload of the same program, which needs no grid, is shown
//! meanwhile; its pipeline depends only on the set of node kinds, so it is often built
//! already. Final pipelines compile in the background (`gpu::Warmer`).

use crate::compile::Program;
use crate::compile::wgsl::{self, Code};
use crate::gpu::SceneUpload;
use crate::scene::Scene;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, TryRecvError, channel};

pub struct Uploads {
    /// What the viewport applies: the final upload, or while that is being built the
    /// quick one (or the unpruned code).
    pub current: Arc<SceneUpload>,
    /// While a grid is (or was) built on a thread: the upload shown until it is there.
    pub quick: Option<Arc<SceneUpload>>,
    /// Changes whenever `current` does.
    pub generation: u64,
    /// The final upload being built on a thread.
    pending: Option<Receiver<SceneUpload>>,
}

impl Uploads {
    pub fn new(scene: &Scene, prog: &Program) -> Uploads {
        let mut u = Uploads {
            current: Arc::new(SceneUpload::with_code(scene, prog, Code::Straight)),
            quick: None,
            generation: 0,
            pending: None,
        };
        u.update(scene, prog);
        u
    }

    /// The scene changed (`prog` is its program).
    pub fn update(&mut self, scene: &Scene, prog: &Program) {
        let code = Code::for_program(prog);
        let looped = || Arc::new(SceneUpload::with_code(scene, prog, Code::Looped));
        self.pending = None;
        if code == Code::Pruned {
            let quick = if wgsl::looped::fits(prog) {
                looped()
            } else {
                Arc::new(SceneUpload::with_code(
                    scene,
                    prog,
                    Code::unpruned(prog, true),
                ))
            };
            let (tx, rx) = channel();
            let (scene, prog) = (scene.clone(), prog.clone());
            let spawned = std::thread::Builder::new()
                .name("zeno grid".into())
                .spawn(move || {
                    let _ = tx.send(SceneUpload::with_code(&scene, &prog, Code::Pruned));
                });
            if spawned.is_ok() {
                self.pending = Some(rx);
            }
            self.current = quick.clone();
            self.quick = Some(quick);
        } else {
            self.current = Arc::new(SceneUpload::with_code(scene, prog, code));
            self.quick = None;
        }
        self.generation += 1;
    }

    /// Takes the final upload once its thread has built it: true when `current` changed.
    pub fn poll(&mut self) -> bool {
        let Some(rx) = &self.pending else {
            return false;
        };
        match rx.try_recv() {
            Ok(up) => {
                self.current = Arc::new(up);
                self.pending = None;
                self.generation += 1;
                true
            }
            Err(TryRecvError::Empty) => false,
            Err(TryRecvError::Disconnected) => {
                self.pending = None;
                false
            }
        }
    }

    /// Whether a final upload is still being built.
    pub fn building(&self) -> bool {
        self.pending.is_some()
    }
}
