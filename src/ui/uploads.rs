//! What the editor hands the viewport after each edit, without blocking the window.
//!
//! - Every edit also gets the scene's upload through the universal interpreter
//!   (`wgsl::universal`), whose one pipeline is built once: the viewport shows it at once
//!   after a structural edit while the scene's own pipeline compiles in the background
//!   (`gpu::Warmer`).
//! - A large scene's grid of pruned programs (2-3 s for the molecule) is built on a thread;
//!   until it is there, `current` is the universal upload (or, for the few scenes it cannot
//!   run, the looped interpreter's). After a value edit the thread rebuilds the grid from
//!   its last one, pruning only the blocks whose program the edit changed
//!   (`wgsl::pruned::rebuild`). Meanwhile the viewport shows the last grid patched for the
//!   edit (`SceneUpload::patched`: the same shader, the cells near the edited objects pruned
//!   again, 15-30 ms on the city); where no patch applies, on a software adapter the last
//!   grid stays in view: there the interpreters are far slower than the wait.

use crate::compile::Program;
use crate::compile::wgsl::{self, Code, pruned::Layout};
use crate::gpu::SceneUpload;
use crate::scene::Scene;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};

/// The grid thread's work.
enum Job {
    /// A grid to build: the edit's number, its scene and program, and whether the edit is
    /// a step of a continuous one (a drag).
    Build(Box<(u64, Scene, Program, bool)>),
    /// The grid of edit number `u64` proven for edits of its node `usize` (the selection)
    /// by steps of `f64` (`wgsl::pruned::prepare`), where it is the last grid built: the
    /// first edit is as quick as the next ones. The grid in view stays; only the count
    /// comes back (`Done::Proven`). A build sent after it drops it, and an edit sent while
    /// it runs stops it (the edit does not wait for it).
    Prepare(u64, usize, f64),
}
/// The grid thread's inbox and outbox, and the number of the newest edit sent to it (a
/// selection's proofs give way to it).
type Worker = (Sender<Job>, Receiver<Done>, Arc<AtomicU64>);

/// The window to wake when a grid is done (set once the window has drawn a frame): while
/// its last grid stays in view for a value edit it draws nothing, so the grid thread has the
/// cores to itself, and its next frame comes as the grid does.
type Wake = Arc<std::sync::OnceLock<eframe::egui::Context>>;

/// How long the last grid stays in view, unrefined, for a value edit's rebuild.
const HOLD_AT_MOST: std::time::Duration = std::time::Duration::from_secs(2);

/// What the grid thread sends back.
enum Done {
    /// The grid of edit number `u64`.
    Grid(u64, Arc<SceneUpload>),
    /// The proofs for a selection (`Job::Prepare`): the blocks pruned again, if any.
    Proven(Option<usize>),
}

pub struct Uploads {
    /// What the viewport applies: the final upload, or while that is being built the
    /// quick one.
    pub current: Arc<SceneUpload>,
    /// The scene through the universal interpreter: shown until `current`'s pipeline is
    /// built (`None` for scenes whose frames nest deeper than it supports).
    pub quick: Option<Arc<SceneUpload>>,
    /// Changes whenever `current` does.
    pub generation: u64,
    /// Selections the grid thread has proven the grid for (`selected`), and the blocks the
    /// last one pruned again.
    pub proven: (u64, Option<usize>),
    /// Edits so far: the grid thread's jobs are numbered by them.
    edits: u64,
    /// The edit whose grid is awaited, if any.
    awaited: Option<u64>,
    /// The grid thread (started by the first scene that needs it): it builds only the
    /// newest job it has, so a slider dragged over a large scene queues no backlog.
    worker: Option<Worker>,
    /// Closed while the CPU stand-in traces: the grid thread waits for it (`standin::gate`).
    gate: Arc<std::sync::atomic::AtomicBool>,
    wake: Wake,
    /// Since when `current` is the last grid kept in view for a value edit whose rebuild
    /// is awaited (`holds`).
    held: Option<std::time::Instant>,
    /// The program of the last update (a value edit keeps its topology).
    prog: Program,
    /// The last grid built in full, with its program: a value edit patches it at once
    /// (`SceneUpload::patched`) while the thread rebuilds it.
    base: Option<(Program, Arc<SceneUpload>)>,
    /// Whether edits get the universal upload: not on a software adapter, where the
    /// interpreter is slower than waiting (lavapipe executes every case of every switch
    /// for every event, masked: 4.6 s for a 160x90 half-resolution pass of the default
    /// scene, against 45 ms with its own code; and its compile took 42 s).
    interpret: bool,
}

impl Uploads {
    /// The uploads of the first scene; `interpret`: whether edits get the universal upload.
    /// `gate`: closed while the stand-in traces, which the grid thread waits for.
    pub fn new(
        scene: &Scene,
        prog: &Program,
        interpret: bool,
        gate: Arc<std::sync::atomic::AtomicBool>,
    ) -> Uploads {
        let mut worker = None;
        let wake = Wake::default();
        let (current, quick, awaited) = plan(
            (1, false),
            scene,
            prog,
            (&mut worker, (&gate, &wake)),
            (interpret, None),
        );
        let base = (current.snapshot.is_some()).then(|| (prog.clone(), current.clone()));
        Uploads {
            current,
            quick,
            generation: 1,
            proven: (0, None),
            edits: 1,
            awaited,
            worker,
            gate,
            wake,
            held: None,
            prog: prog.clone(),
            base,
            interpret,
        }
    }

    /// Whether edits get the universal upload.
    pub fn interprets(&self) -> bool {
        self.interpret
    }

    /// The scene changed (`prog` is its program); `drag`: by a step of a continuous edit.
    pub fn update(&mut self, scene: &Scene, prog: &Program, drag: bool) {
        let shown = self.current.clone();
        let value_edit = wgsl::pruned::same_topology(&self.prog, prog);
        if !value_edit {
            self.base = None;
        }
        let patched = (self.base.as_ref())
            .and_then(|(p, up)| SceneUpload::patched(scene, prog, (up, p)))
            .map(Arc::new);
        let was_patched = patched.is_some();
        self.prog = prog.clone();
        self.edits += 1;
        (self.current, self.quick, self.awaited) = plan(
            (self.edits, drag),
            scene,
            prog,
            (&mut self.worker, (&self.gate, &self.wake)),
            (self.interpret, patched),
        );
        if current_is_grid(&self.current) && self.awaited.is_none() {
            self.base = Some((prog.clone(), self.current.clone()));
        }
        // A value edit of a grid: its patch at once (`plan` shows it while the thread
        // rebuilds), the same shader; where there is none, on a software adapter, the last
        // grid stays until the rebuilt one is there, unchanged for the viewport.
        if !was_patched
            && value_edit
            && !self.interpret
            && self.awaited.is_some()
            && shown.shader_code == Code::Pruned
        {
            self.current = shown;
            self.held.get_or_insert_with(std::time::Instant::now);
        } else {
            self.generation += 1;
            self.held = None;
        }
    }

    /// Takes the awaited grid once the thread has built it: true when `current` changed.
    pub fn poll(&mut self) -> bool {
        let Some((_, done, _)) = &self.worker else {
            return false;
        };
        let mut changed = false;
        while let Ok(msg) = done.try_recv() {
            let (id, up) = match msg {
                Done::Grid(id, up) => (id, up),
                Done::Proven(blocks) => {
                    self.proven = (self.proven.0 + 1, blocks);
                    continue;
                }
            };
            if Some(id) == self.awaited {
                self.held = None;
                if current_is_grid(&up) {
                    self.base = Some((self.prog.clone(), up.clone()));
                }
                self.current = up;
                self.awaited = None;
                self.generation += 1;
                changed = true;
            }
        }
        changed
    }

    /// Node `node` of the scene's program was selected: the grid thread proves its grid's
    /// blocks for edits of the node's object by steps of a hundredth of the node's bounding
    /// radius, or of a blend of the spine's radius by hundredths of it
    /// (`wgsl::pruned::prepare`), once the grid is there.
    pub fn selected(&mut self, node: usize) {
        let step = (self.prog.nodes.get(node))
            .and_then(|n| n.info.bound)
            .map(|b| 0.01 * b.radius);
        let (Some(step), Some((tx, ..))) = (step, &self.worker) else {
            return;
        };
        if current_is_grid(&self.current) || self.awaited.is_some() {
            let _ = tx.send(Job::Prepare(self.edits, node, step));
        }
    }

    /// Whether a grid is still being built.
    pub fn building(&self) -> bool {
        self.awaited.is_some()
    }

    /// Whether the last grid is kept in view for a value edit whose rebuild is awaited (on
    /// a software adapter, for up to 2 s): refining it is work for a picture about to be
    /// replaced, on the cores the rebuild needs (lavapipe's too), so the viewport waits;
    /// the grid thread wakes the window (`wake_with`).
    pub fn holds(&self) -> bool {
        self.held.is_some_and(|t| t.elapsed() < HOLD_AT_MOST)
    }

    /// The window the grid thread wakes when a grid is done.
    pub fn wake_with(&self, ctx: &eframe::egui::Context) {
        if self.wake.get().is_none() {
            let _ = self.wake.set(ctx.clone());
        }
    }
}

/// Whether `up` is a grid built in full, which value edits can patch.
fn current_is_grid(up: &SceneUpload) -> bool {
    up.snapshot.is_some() && up.shader_code == Code::Pruned
}

/// The uploads of edit number `edit`: (current, quick, the edit whose grid is awaited). A
/// pruned scene's grid goes to the thread, and the last grid `patched` for the edit, or the
/// universal upload, or the looped one stands in until it is back.
fn plan(
    (edit, drag): (u64, bool),
    scene: &Scene,
    prog: &Program,
    (slot, shared): (
        &mut Option<Worker>,
        (&Arc<std::sync::atomic::AtomicBool>, &Wake),
    ),
    (interpret, patched): (bool, Option<Arc<SceneUpload>>),
) -> (Arc<SceneUpload>, Option<Arc<SceneUpload>>, Option<u64>) {
    let quick = interpret
        .then(|| SceneUpload::interpreted(scene, prog).map(Arc::new))
        .flatten();
    let code = Code::for_program(prog);
    if code != Code::Pruned {
        let current = Arc::new(SceneUpload::with_code(scene, prog, code));
        return (current, quick, None);
    }
    let job = Job::Build(Box::new((edit, scene.clone(), prog.clone(), drag)));
    let sent = worker(slot, shared).map(|(tx, _, newest)| {
        newest.store(edit, Ordering::Relaxed);
        tx.send(job)
    });
    if let Some(Ok(())) = sent {
        let stopgap = match (patched, &quick) {
            (Some(p), _) => p,
            (None, Some(q)) => q.clone(),
            (None, None) => Arc::new(SceneUpload::with_code(
                scene,
                prog,
                Code::unpruned(prog, true),
            )),
        };
        (stopgap, quick, Some(edit))
    } else {
        // No thread: build it here.
        let current = Arc::new(SceneUpload::with_code(scene, prog, Code::Pruned));
        (current, quick, None)
    }
}

/// The grid thread's inbox, the thread started on first use.
fn worker<'a>(
    slot: &'a mut Option<Worker>,
    (gate, wake): (&Arc<std::sync::atomic::AtomicBool>, &Wake),
) -> Option<&'a Worker> {
    if slot.is_none() {
        let (gate, wake) = (gate.clone(), wake.clone());
        let (jobs, inbox) = channel::<Job>();
        let (outbox, done) = channel();
        let newest = Arc::new(AtomicU64::new(0));
        let edits = newest.clone();
        std::thread::Builder::new()
            .name("zeno grid".into())
            .spawn(move || {
                let mut grids = Grids::default();
                // The edit of the last grid built.
                let mut built = 0;
                while let Ok(job) = inbox.recv() {
                    // Only the newest edit matters, and the selection since.
                    let (mut build, mut prepare) = (None, None);
                    for job in std::iter::once(job).chain(inbox.try_iter()) {
                        match job {
                            Job::Build(b) => (build, prepare) = (Some(b), None),
                            p @ Job::Prepare(..) => prepare = Some(p),
                        }
                    }
                    super::standin::wait_for(&gate);
                    if let Some(b) = build {
                        let (id, scene, prog, drag) = *b;
                        built = id;
                        let up = grids.build(scene, prog, drag);
                        if outbox.send(Done::Grid(id, up)).is_err() {
                            return;
                        }
                        if let Some(ctx) = wake.get() {
                            ctx.request_repaint();
                        }
                        grids.ready_spare();
                    }
                    if let Some(Job::Prepare(edit, node, step)) = prepare
                        && edit == built
                        && grids.last.is_some()
                    {
                        // An edit sent meanwhile stops it: the blocks not reached yet
                        // stay as they are.
                        let stop = || edits.load(Ordering::Relaxed) != built;
                        let blocks = grids.prepare((node, step), &stop);
                        if outbox.send(Done::Proven(blocks)).is_err() {
                            return;
                        }
                    }
                }
            })
            .ok()?;
        *slot = Some((jobs, done, newest));
    }
    slot.as_ref()
}

/// A grid as the grid thread keeps it: its scene, program, upload and layout.
#[derive(Clone)]
struct Built {
    scene: Scene,
    prog: Program,
    up: Arc<SceneUpload>,
    layout: Layout,
}

/// The grid thread's grids and buffers (the editor bench builds with them too).
#[derive(Default)]
pub struct Grids {
    /// The last grid built: the next value edit rebuilds it.
    last: Option<Built>,
    /// The grid as it was before the drag under way or last ended began (or the one an
    /// undo of it left): the drag's undo, and then its redo, take it as it is instead of
    /// pruning the blocks of every step again (on the molecule 4,700 blocks, 500 ms).
    rest: Option<Built>,
    /// Whether the last grid built was a drag's step.
    dragging: bool,
    /// Grids built before the last: a rebuild writes into the buffer of one the window has
    /// let go of, or into `spare`, made ready after a grid is built afresh (so the first
    /// edit's buffer is in memory too).
    sent: Vec<Arc<SceneUpload>>,
    spare: Vec<f32>,
    /// Whether the last grid was built afresh (its spare buffer is not made yet).
    fresh: bool,
}

impl Grids {
    /// The upload of `scene` (program `prog`; `drag`: a step of a continuous edit): the grid
    /// at rest where that is its scene's, else its grid rebuilt from the last one where it
    /// can be, else built afresh (or the code without a grid, for scenes that have none).
    pub fn build(&mut self, scene: Scene, prog: Program, drag: bool) -> Arc<SceneUpload> {
        if let Some(rest) = self
            .rest
            .take_if(|r| r.scene == scene && same_values(&r.prog, &prog))
        {
            let up = rest.up.clone();
            self.rest = self.last.replace(rest);
            self.dragging = false;
            return up;
        }
        if drag && !self.dragging {
            self.rest = self.last.clone();
        }
        self.dragging = drag;
        let (fresh, (up, layout)) = match self.last.take() {
            Some(b) => {
                if self.spare.capacity() < b.up.params.len() {
                    self.spare = reclaim(&mut self.sent);
                }
                let into = std::mem::take(&mut self.spare);
                let before = Some((&*b.up, &b.prog, b.layout, into));
                let r = SceneUpload::pruned(&scene, &prog, before, drag);
                self.sent.push(b.up);
                (false, r)
            }
            None => (true, SceneUpload::pruned(&scene, &prog, None, false)),
        };
        let up = Arc::new(up);
        self.fresh = fresh;
        self.last = layout.map(|layout| Built {
            scene,
            prog,
            up: up.clone(),
            layout,
        });
        up
    }

    /// After a grid built afresh: its spare buffer (`SceneUpload::spare`), for the first
    /// edit's rebuild.
    pub fn ready_spare(&mut self) {
        if let (true, Some(b)) = (std::mem::take(&mut self.fresh), &self.last) {
            self.spare = b.up.spare();
        }
    }

    /// The last grid built, and its program: what a value edit's patch starts from.
    pub fn last(&self) -> Option<(&Program, &Arc<SceneUpload>)> {
        self.last.as_ref().map(|b| (&b.prog, &b.up))
    }

    /// Proves the last grid for edits of node `node` by steps of `step`
    /// (`wgsl::pruned::prepare`; `stop` ends it early): the blocks pruned again, if any.
    pub fn prepare(
        &mut self,
        (node, step): (usize, f64),
        stop: &(dyn Fn() -> bool + Sync),
    ) -> Option<usize> {
        let b = self.last.as_mut()?;
        wgsl::pruned::prepare(&b.prog, &mut b.layout, (node, step), stop)
    }
}

/// Whether `a` and `b` are the same program, values included.
fn same_values(a: &Program, b: &Program) -> bool {
    wgsl::pruned::same_topology(a, b) && (a.code.iter().zip(&b.code)).all(|(x, y)| x.op == y.op)
}

/// The buffer of a grid in `sent` that nothing else holds any more (its pages are in
/// memory already), or an empty one; keeps the two newest of the others.
fn reclaim(sent: &mut Vec<Arc<SceneUpload>>) -> Vec<f32> {
    let mut spare = Vec::new();
    for up in std::mem::take(sent) {
        match Arc::try_unwrap(up) {
            Ok(up) if spare.is_empty() => spare = up.params,
            Ok(_) => {}
            Err(up) => sent.push(up),
        }
    }
    let extra = sent.len().saturating_sub(2);
    sent.drain(..extra);
    spare
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compile::compile;
    use std::time::{Duration, Instant};

    /// A union of `n` moved spheres (pruned code), sphere 7 at the centre of radius `r`.
    fn spheres(n: usize, r: f64) -> (Scene, Program) {
        spheres_scaled(n, r, 1.0)
    }

    /// As `spheres`, the other spheres' radii scaled by `s`.
    fn spheres_scaled(n: usize, r: f64, s: f64) -> (Scene, Program) {
        let kids: Vec<String> = (0..n)
            .map(|i| {
                let a = if i == 7 { 0.0 } else { i as f64 * 0.7 };
                format!(
                    r#"{{"type": "transform", "translate": [{:.3}, {:.3}, {:.3}], "child": {{"type": "sphere", "radius": {}}}}}"#,
                    a.sin(),
                    if i == 7 { 0.0 } else { (a * 1.3).cos() },
                    (a * 0.4).sin(),
                    if i == 7 { r } else { 0.1 * s }
                )
            })
            .collect();
        let doc = format!(
            r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}, "root": {{"type": "union", "children": [{}]}}}}"#,
            kids.join(", ")
        );
        let scene = crate::scene::from_json_str(&doc, "spheres").expect("scene");
        let prog = compile(&scene.root, scene.render.max_distance());
        (scene, prog)
    }

    /// A left-deep chain of `n` smooth unions of moved spheres (the molecule's structure),
    /// sphere `n / 2` of radius `r`.
    fn chain(n: usize, r: f64) -> (Scene, Program) {
        let mut node = String::new();
        for i in 0..n {
            let a = i as f64 * 0.7;
            let sphere = format!(
                r#"{{"type": "transform", "translate": [{:.3}, {:.3}, {:.3}], "child": {{"type": "sphere", "radius": {}}}}}"#,
                a.sin(),
                (a * 1.3).cos(),
                (a * 0.4).sin(),
                if i == n / 2 { r } else { 0.1 }
            );
            node = if i == 0 {
                sphere
            } else {
                format!(
                    r#"{{"type": "blend", "mode": "polynomial", "op": "union", "radius": 0.03, "children": [{node}, {sphere}]}}"#
                )
            };
        }
        let doc = format!(
            r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}, "root": {node}}}"#
        );
        let scene = crate::scene::from_json_str(&doc, "chain").expect("scene");
        let prog = compile(&scene.root, scene.render.max_distance());
        (scene, prog)
    }

    /// A drag's steps rebuild the grid; its undo takes the grid from before the drag as it
    /// was, and its redo the drag's last one, with nothing pruned again; an edit after
    /// that rebuilds from the grid the undo brought back.
    #[test]
    fn a_drags_undo_and_redo_take_the_grids_they_return_to() {
        let mut g = Grids::default();
        let (scene, prog) = chain(60, 0.1);
        let before = g.build(scene.clone(), prog.clone(), false);
        assert!(before.cells.is_some(), "a grid");
        let mut after = before.clone();
        for r in [0.104, 0.108, 0.112] {
            let (s, p) = chain(60, r);
            after = g.build(s, p, true);
            assert!(!Arc::ptr_eq(&after, &before));
        }
        let (last_scene, last_prog) = chain(60, 0.112);
        assert!(Arc::ptr_eq(
            &g.build(scene.clone(), prog.clone(), false),
            &before
        ));
        assert!(Arc::ptr_eq(&g.build(last_scene, last_prog, false), &after));
        assert!(Arc::ptr_eq(&g.build(scene, prog, false), &before));
        let (s, p) = chain(60, 0.101);
        let next = g.build(s, p, false);
        let cells = next.cells.clone().expect("a grid");
        assert!(
            cells.blocks_kept > 0,
            "rebuilt from the grid brought back: {cells:?}"
        );
    }

    /// A rebuild writes into the buffer of a grid only the grid thread still holds; the
    /// grids the window shows stay, the two newest kept for later.
    #[test]
    fn a_grid_the_window_let_go_of_gives_its_buffer_to_the_next_rebuild() {
        let (scene, prog) = spheres(12, 0.2);
        let grid = |words: usize| {
            let mut up = SceneUpload::new(&scene, &prog);
            up.params = vec![1.0; words];
            Arc::new(up)
        };
        let (shown, held) = (grid(3), grid(5));
        let window = held.clone();
        let mut sent = vec![grid(7), shown.clone(), held];
        drop(shown);
        // The oldest one nobody else holds gives its buffer; the next, let go of too, is
        // dropped rather than kept.
        let spare = reclaim(&mut sent);
        assert_eq!(spare.len(), 7);
        assert_eq!(sent.len(), 1, "only the grid the window holds stays");
        assert!(Arc::ptr_eq(&sent[0], &window));
        assert!(reclaim(&mut sent).is_empty(), "nothing let go of");
        drop(window);
        assert_eq!(reclaim(&mut sent).len(), 5);
        assert!(sent.is_empty());
    }

    /// A sphere of a smooth-union chain edited by a hair shows the patched grid at once
    /// (every cell's slack covers the edit), then the rebuilt one.
    #[test]
    fn a_value_edit_of_a_smooth_chain_shows_a_patch_at_once() {
        let (scene, prog) = chain(60, 0.1);
        assert_eq!(Code::for_program(&prog), Code::Pruned);
        let mut u = Uploads::new(&scene, &prog, false, Default::default());
        assert!(wait(&mut u), "the first grid");
        let generation = u.generation;
        let (scene, prog) = chain(60, 0.1 + 1e-9);
        u.update(&scene, &prog, false);
        assert!(u.generation > generation, "shown at once");
        assert!(
            u.current.snapshot.is_none(),
            "a patch, not a grid built in full"
        );
        assert!(wait(&mut u), "the rebuilt grid");
        assert!(u.current.snapshot.is_some());
    }

    /// Selecting a sphere of a smooth-union chain has the grid thread prove the grid for its
    /// edits (`Uploads::selected`): its first edit then prunes fewer blocks again than the
    /// same edit without the selection.
    #[test]
    fn a_selection_proves_the_grid_for_its_first_edit() {
        let (scene, prog) = chain(60, 0.1);
        let (edited, next) = chain(60, 0.103);
        let sphere = (prog.code.iter().zip(&next.code))
            .position(|(a, b)| a.op != b.op)
            .expect("an edit");
        let mut pruned = Vec::new();
        for select in [false, true] {
            let mut u = Uploads::new(&scene, &prog, false, Default::default());
            assert!(wait(&mut u), "the first grid");
            if select {
                u.selected(sphere);
                let start = Instant::now();
                while u.proven.0 == 0 && start.elapsed() < Duration::from_secs(30) {
                    u.poll();
                    std::thread::sleep(Duration::from_millis(2));
                }
                assert!(u.proven.1.is_some_and(|n| n > 0), "{:?}", u.proven);
            }
            u.update(&edited, &next, false);
            assert!(wait(&mut u), "the rebuilt grid");
            pruned.push(u.current.cells.clone().expect("a grid").blocks_pruned);
        }
        assert!(pruned[1] * 2 < pruned[0], "{pruned:?}");
    }

    fn wait(u: &mut Uploads) -> bool {
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(30) {
            if u.poll() {
                return true;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        false
    }

    #[test]
    fn a_value_edit_shows_the_patched_grid_at_once_then_the_rebuilt_one() {
        let (scene, prog) = spheres(80, 0.1);
        assert_eq!(Code::for_program(&prog), Code::Pruned);
        let mut u = Uploads::new(&scene, &prog, false, Default::default());
        assert!(u.building());
        assert!(wait(&mut u), "the first grid");
        assert_eq!(u.current.shader_code, Code::Pruned);
        let (shown, generation) = (u.current.clone(), u.generation);
        // A value edit of one sphere: its patch at once, with the same shader.
        let (scene, prog) = spheres(80, 0.14);
        u.update(&scene, &prog, false);
        assert!(u.generation > generation && !Arc::ptr_eq(&u.current, &shown));
        assert_eq!(u.current.shader.source, shown.shader.source);
        assert!(
            u.current.snapshot.is_none(),
            "a patch, not a grid built in full"
        );
        assert!(u.building());
        assert!(!u.holds(), "a patch is refined as it comes");
        assert!(wait(&mut u), "the rebuilt grid");
        assert!(u.current.snapshot.is_some());
        let cells = u.current.cells.clone().expect("a grid");
        assert!(cells.blocks_kept > 0, "nothing kept: {cells:?}");
        // An edit of every sphere is no patch's: the last grid stays in view meanwhile.
        let (shown, generation) = (u.current.clone(), u.generation);
        let (scene, prog) = spheres_scaled(80, 0.14, 1.1);
        u.update(&scene, &prog, false);
        assert!(Arc::ptr_eq(&u.current, &shown) && u.generation == generation);
        assert!(u.building());
        assert!(u.holds(), "the viewport does not refine a grid about to go");
        assert!(wait(&mut u), "the rebuilt grid");
        assert!(u.generation > generation);
        assert!(!u.holds());
        // A structural edit shows the looped stopgap at once, as before.
        let (scene, prog) = spheres(79, 0.14);
        let generation = u.generation;
        u.update(&scene, &prog, false);
        assert!(u.generation > generation);
        assert_ne!(u.current.shader_code, Code::Pruned);
        assert!(wait(&mut u), "the new grid");
        assert_eq!(u.current.shader_code, Code::Pruned);
    }
}
