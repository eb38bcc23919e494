//! A CPU stand-in for the preview after a structural edit on a software adapter. There the
//! new pipeline takes lavapipe 0.85-1.8 s to compile and the universal interpreter is too
//! slow to stand in (`Uploads::interpret`), but the CPU reference tracer is native code on
//! the same cores: it traces a coarse picture of the new scene (about 1,000 rays, tens of
//! milliseconds for the assets) on a thread, and the viewport shows it until the pipeline
//! is there (`Renderer::show_image`). The compile waits for it (at most [`PATIENCE`]), as it
//! would take half the cores.

use crate::accel::Accel;
use crate::compile::Program;
use crate::gpu::CoarseImage;
use crate::scene::{Camera, Scene};
use crate::trace::{AaMode, RenderOptions, render};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};

/// The longest a compile waits for its stand-in.
pub const PATIENCE: std::time::Duration = std::time::Duration::from_millis(400);

/// About this many rays, so that the assets take 1-50 ms on two cores and the stand-in shows
/// within 100 ms of the edit (a 1280x720 viewport gets 43 x 24 blocks): the block size
/// follows from the viewport's size.
const RAYS: u32 = 1024;

/// Whether `prog`'s stand-in traces quickly: a program of fewer nodes than the GPU's looped
/// code takes (large scenes' looped code keeps its pipeline across most edits), or a union of
/// many objects, which the tree of bounding boxes evaluates in a few of them (the city,
/// 2,767 nodes: 20-40 ms; a large blend has no such shortcut and takes seconds).
pub fn quick(prog: &Program) -> bool {
    prog.code.len() < crate::compile::wgsl::looped::LOOPED_MIN_NODES
        || Accel::auto(prog, RAYS as u64).hierarchy
}

/// A stand-in to trace: the document's revision, the scene, its program, the viewport's
/// camera and size in pixels.
type Job = Box<(u64, Scene, Arc<Program>, Camera, [u32; 2])>;

/// The stand-in thread (started on first use): it traces only the newest job, and a newer
/// job cancels the one being traced.
pub struct StandIn {
    jobs: Option<Sender<Job>>,
    done: Option<Receiver<(u64, CoarseImage)>>,
    cancel: Arc<AtomicBool>,
    /// Closed (true) from `hold` until the stand-in is traced: the grid thread waits
    /// meanwhile (`wait_for`), since pruning the city's grid took one of the two cores the
    /// stand-in needs (its trace took 34-75 ms beside it, 22-34 ms alone).
    gate: Arc<AtomicBool>,
    latest: Option<(u64, Arc<CoarseImage>)>,
    /// The document's revision last requested, and when.
    requested: Option<(u64, std::time::Instant)>,
}

impl Default for StandIn {
    fn default() -> StandIn {
        StandIn {
            jobs: None,
            done: None,
            cancel: Arc::new(AtomicBool::new(false)),
            gate: Arc::new(AtomicBool::new(false)),
            latest: None,
            requested: None,
        }
    }
}

impl StandIn {
    /// The gate that `hold` closes, for threads that give way to the stand-in.
    pub fn gate(&self) -> Arc<AtomicBool> {
        self.gate.clone()
    }

    /// Closes the gate before a stand-in is requested (work that the edit starts meanwhile
    /// waits for it); `release` opens it where none is.
    pub fn hold(&self) {
        self.gate.store(true, Ordering::Relaxed);
    }

    pub fn release(&self) {
        self.gate.store(false, Ordering::Relaxed);
    }

    /// Traces a stand-in of `scene` for the document's `revision` (replacing any older request).
    pub fn request(
        &mut self,
        revision: u64,
        scene: &Scene,
        prog: Arc<Program>,
        camera: Camera,
        size: [u32; 2],
    ) {
        if self.jobs.is_none() {
            self.start();
        }
        self.cancel.store(true, Ordering::Relaxed);
        self.requested = Some((revision, std::time::Instant::now()));
        let job = Box::new((revision, scene.clone(), prog, camera, size));
        if let Some(tx) = &self.jobs
            && tx.send(job).is_err()
        {
            self.jobs = None;
        }
    }

    fn start(&mut self) {
        let (jobs, inbox) = channel::<Job>();
        let (outbox, done) = channel();
        let cancel = self.cancel.clone();
        let gate = self.gate.clone();
        let started = std::thread::Builder::new()
            .name("zeno stand-in".into())
            .spawn(move || {
                while let Ok(mut job) = inbox.recv() {
                    while let Ok(newer) = inbox.try_recv() {
                        job = newer;
                    }
                    cancel.store(false, Ordering::Relaxed);
                    let (revision, scene, prog, camera, size) = *job;
                    let img = coarse_image(&scene, &prog, camera, size, &cancel);
                    gate.store(false, Ordering::Relaxed);
                    if let Some(img) = img
                        && outbox.send((revision, img)).is_err()
                    {
                        return;
                    }
                }
            });
        if started.is_ok() {
            self.jobs = Some(jobs);
            self.done = Some(done);
        }
    }

    /// Whether the stand-in of the document's `revision` is being traced (for at most
    /// [`PATIENCE`]: a thread that died must not hold anything up). The viewport waits for
    /// it before it starts the pipeline's compile, which would take half of the two cores.
    pub fn pending(&self, revision: u64) -> bool {
        self.requested
            .is_some_and(|(g, at)| g == revision && at.elapsed() < PATIENCE)
            && self.latest.as_ref().is_none_or(|(g, _)| *g != revision)
    }

    /// The stand-in of the document's `revision`, once traced; while it is
    /// [`pending`](Self::pending), waiting up to `wait` for it (so that it shows in the frame
    /// of the edit, not in the next: an egui frame on lavapipe takes 100 ms or more).
    pub fn image_for(
        &mut self,
        revision: u64,
        wait: std::time::Duration,
    ) -> Option<Arc<CoarseImage>> {
        if let Some(rx) = &self.done {
            while let Ok((g, img)) = rx.try_recv() {
                self.latest = Some((g, Arc::new(img)));
            }
        }
        if self.pending(revision)
            && let Some(rx) = &self.done
        {
            let until = std::time::Instant::now() + wait;
            while let Some(left) = until.checked_duration_since(std::time::Instant::now()) {
                match rx.recv_timeout(left) {
                    Ok((g, img)) => {
                        let here = g == revision;
                        self.latest = Some((g, Arc::new(img)));
                        if here {
                            break;
                        }
                    }
                    Err(_) => break,
                }
            }
        }
        match &self.latest {
            Some((g, img)) if *g == revision => Some(img.clone()),
            _ => None,
        }
    }
}

impl Drop for StandIn {
    fn drop(&mut self) {
        // The CPU tracer touches no driver: the thread ends with its render, unjoined.
        self.cancel.store(true, Ordering::Relaxed);
        self.gate.store(false, Ordering::Relaxed);
    }
}

/// Waits while `gate` is closed (a stand-in is being traced), at most [`PATIENCE`].
pub fn wait_for(gate: &AtomicBool) {
    let start = std::time::Instant::now();
    while gate.load(Ordering::Relaxed) && start.elapsed() < PATIENCE {
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
}

/// The block size for a viewport of `size` pixels: about [`RAYS`] blocks.
pub fn block_for(size: [u32; 2]) -> u32 {
    let pixels = size[0] as f64 * size[1] as f64;
    ((pixels / RAYS as f64).sqrt().ceil() as u32).max(1)
}

/// `scene` (with the viewport's camera) traced by the CPU reference at one ray per block of
/// a `size` image; `None` if cancelled. The blocks at the right and bottom edges may reach
/// past the image, so the picture is stretched by under a block.
pub fn coarse_image(
    scene: &Scene,
    prog: &Program,
    camera: Camera,
    size: [u32; 2],
    cancel: &AtomicBool,
) -> Option<CoarseImage> {
    let block = block_for(size);
    let (cols, rows) = (size[0].div_ceil(block), size[1].div_ceil(block));
    let mut scene = scene.clone();
    scene.camera = camera;
    let opts = RenderOptions {
        width: cols,
        height: rows,
        aa: AaMode::None,
        // Not the per-cell programs: building them does not pay off over so few rays
        // (default scene at 2,000 rays: 80 ms with, 47 ms without).
        accel: Accel {
            prune: false,
            ..Accel::auto(prog, cols as u64 * rows as u64)
        },
        ..RenderOptions::from_scene(&scene)
    };
    let frame = render(&scene, prog, &opts, cancel).ok()?;
    let rgba = crate::export::png::to_srgb8(&frame.color)
        .chunks_exact(3)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], 255]))
        .collect();
    Some(CoarseImage {
        size,
        block,
        cols,
        rows,
        color: frame.color,
        rgba,
        depth: frame.depth,
    })
}
