//! The editor's exports: an image (settings, the frame guide that shows in the viewport what
//! the export will contain, the CPU reference render) or a mesh (`crate::mesh`), each
//! running off the UI thread with its progress and a cancel switch.

use crate::export::job::{ExportJob, JobError};
use crate::scene::{self, Camera, Scene};
use crate::trace::{AaMode, RenderOptions};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The antialiasing choices of the export dialog, each with what it costs and buys.
pub const AA_CHOICES: [(&str, &str); 6] = [
    (
        "none",
        "One ray through each pixel's centre: the fastest, with jagged silhouettes.",
    ),
    (
        "cone",
        "Hart's cone tracing (Sect. 3): each pixel's cone estimates how much of it a \
         silhouette covers. About the cost of none; smooth edges.",
    ),
    (
        "ss:2",
        "2 x 2 stratified rays per pixel: 4 times the cost of none.",
    ),
    (
        "ss:4",
        "4 x 4 stratified rays per pixel: 16 times the cost; the reference for edges.",
    ),
    (
        "adaptive:4",
        "Cone tracing, then 4 x 4 rays only on the pixels where an edge was found.",
    ),
    (
        "adaptive:8",
        "Cone tracing, then 8 x 8 rays on edge pixels: the finest edges for their cost.",
    ),
];

/// Export dialog settings.
#[derive(Clone, Debug)]
pub struct ExportSettings {
    pub width: u32,
    pub height: u32,
    pub aa: String,
    pub output: String,
    /// The dialog shows the mesh tab.
    pub mesh: bool,
    /// The mesh's file (by extension: `mesh::write::Format`), cells per side, whether
    /// ground planes go, whether edges collapse (`mesh::simplify`), and whether cells are
    /// finer only where the triangles need it (`mesh::bisect`, from an eighth as many per
    /// side).
    pub mesh_output: String,
    pub resolution: u32,
    pub bounded_only: bool,
    pub simplify: bool,
    pub adaptive: bool,
}

impl ExportSettings {
    /// The scene's size, cone tracing, and a PNG named after the document beside it.
    pub fn for_document(scene: &Scene, suggested: &std::path::Path) -> ExportSettings {
        ExportSettings {
            width: scene.render.width(),
            height: scene.render.height(),
            aa: "cone".into(),
            output: suggested.with_extension("png").display().to_string(),
            mesh: false,
            mesh_output: suggested.with_extension("stl").display().to_string(),
            resolution: 128,
            bounded_only: true,
            simplify: true,
            adaptive: true,
        }
    }
}

/// Where the export's frame lies in a viewport of `view` pixels: the largest rectangle of
/// the export's aspect that fits with a margin, centred, as (x, y, width, height) in pixels.
pub fn frame_guide(view: [f32; 2], export: [u32; 2]) -> [f32; 4] {
    let (ew, eh) = (export[0].max(1) as f32, export[1].max(1) as f32);
    let s = 0.92 * (view[0] / ew).min(view[1] / eh);
    let (w, h) = (ew * s, eh * s);
    [(view[0] - w) * 0.5, (view[1] - h) * 0.5, w, h]
}

/// The camera that renders exactly the frame guide: the view's camera with its vertical
/// field of view narrowed to the guide's height (rays are uniform in tan of the angle).
pub fn export_camera(view_camera: &Camera, view: [f32; 2], export: [u32; 2]) -> Camera {
    let g = frame_guide(view, export);
    let fov = view_camera.fov_y.unwrap_or(40.0).to_radians();
    let half = ((fov * 0.5).tan() * (g[3] / view[1].max(1.0)) as f64).atan();
    Camera {
        fov_y: Some(half.to_degrees() * 2.0),
        ..view_camera.clone()
    }
}

/// A CPU export running off the UI thread.
pub struct Export {
    pub cancel: Arc<AtomicBool>,
    /// The fraction done.
    done: Box<dyn Fn() -> f32 + Send>,
    started: Instant,
    result: Arc<Mutex<Option<Result<String, String>>>>,
}

impl Export {
    /// Renders `scene` as `zeno render` does (the accelerations `auto` picks) and writes the
    /// PNG, with the scene and these settings embedded, atomically to `out`.
    pub fn spawn(scene: Scene, s: &ExportSettings) -> Result<Export, String> {
        let aa =
            s.aa.parse::<AaMode>()
                .map_err(|e| format!("antialiasing: {e}"))?;
        let out = PathBuf::from(s.output.trim());
        if out.as_os_str().is_empty() {
            return Err("export: choose an output file".into());
        }
        if out.is_dir() {
            return Err(format!("{}: is a directory, not a file", out.display()));
        }
        let mut opts = RenderOptions::from_scene(&scene);
        opts.width = s.width.clamp(1, scene::MAX_IMAGE_SIDE);
        opts.height = s.height.clamp(1, scene::MAX_IMAGE_SIDE);
        opts.aa = aa;
        let rows = Arc::new(AtomicU64::new(0));
        opts.rows_done = Some(rows.clone());
        let cancel = Arc::new(AtomicBool::new(false));
        let result = Arc::new(Mutex::new(None));
        let (c, r) = (cancel.clone(), result.clone());
        let height = opts.height;
        std::thread::spawn(move || {
            let res = render_png(scene, opts, out, &c);
            give_back_memory();
            if let Ok(mut slot) = r.lock() {
                *slot = Some(res);
            }
        });
        Ok(Export {
            cancel,
            done: Box::new(move || rows.load(Ordering::Relaxed) as f32 / height.max(1) as f32),
            started: Instant::now(),
            result,
        })
    }

    /// Meshes `scene` as `zeno mesh` does (`crate::mesh`) and writes the file by its
    /// extension, atomically.
    pub fn spawn_mesh(scene: Scene, s: &ExportSettings) -> Result<Export, String> {
        let out = PathBuf::from(s.mesh_output.trim());
        if out.as_os_str().is_empty() {
            return Err("mesh export: choose an output file".into());
        }
        if out.is_dir() {
            return Err(format!("{}: is a directory, not a file", out.display()));
        }
        let format =
            crate::mesh::write::Format::of(&out).map_err(|e| format!("{}: {e}", out.display()))?;
        let mut prog = crate::compile::compile(&scene.root, scene.render.max_distance());
        if s.bounded_only {
            prog = crate::mesh::bounded_part(&prog)
                .ok_or("mesh export: nothing bounded to mesh without the ground planes")?;
        }
        let resolution = s.resolution.clamp(8, crate::mesh::MAX_RESOLUTION);
        // The status bar's cancel is the mesher's own switch.
        let cancel = Arc::new(AtomicBool::new(false));
        let progress = Arc::new(crate::mesh::Progress::cancelled_by(cancel.clone()));
        let result = Arc::new(Mutex::new(None));
        let (p, r) = (progress.clone(), result.clone());
        let opts = crate::mesh::Options {
            simplify: s.simplify,
            coarsest: if s.adaptive {
                (resolution / 8).max(8)
            } else {
                resolution
            },
            // The tolerance `zeno mesh` chooses by default.
            ..crate::mesh::Options::at(&prog, resolution)
        };
        std::thread::spawn(move || {
            let res = write_mesh(&prog, opts, (format, &out), &p);
            drop(prog);
            give_back_memory();
            if let Ok(mut slot) = r.lock() {
                *slot = Some(res);
            }
        });
        Ok(Export {
            cancel,
            done: Box::new(move || progress.fraction()),
            started: Instant::now(),
            result,
        })
    }

    /// The finished export's message, once.
    pub fn poll(&self) -> Option<Result<String, String>> {
        self.result.lock().ok().and_then(|mut r| r.take())
    }

    /// Fraction of rows done, and the estimated time left.
    pub fn progress(&self) -> (f32, Option<Duration>) {
        let f = (self.done)();
        let left = (f > 0.01).then(|| self.started.elapsed().mul_f32((1.0 - f).max(0.0) / f));
        (f.clamp(0.0, 1.0), left)
    }
}

/// Returns the heap that a large export freed to the system: glibc keeps freed memory in
/// its arenas (the editor held 840 MB after a cancelled mesh of 1024 cells per side).
fn give_back_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only releases free memory at the top of glibc's heaps.
    unsafe {
        libc::malloc_trim(0);
    }
}

fn write_mesh(
    prog: &crate::compile::Program,
    opts: crate::mesh::Options,
    (format, out): (crate::mesh::write::Format, &std::path::Path),
    progress: &crate::mesh::Progress,
) -> Result<String, String> {
    use crate::mesh::MeshError;
    let (m, report) = crate::mesh::mesh_with(prog, opts, progress).map_err(|e| match e {
        MeshError::Cancelled => "mesh export cancelled".to_string(),
        MeshError::Unbounded => "mesh export: the solid is unbounded (a plane or an \
                 infinite shape); leave out the ground planes"
            .to_string(),
    })?;
    let mut staged = crate::export::atomic::Staged::default();
    crate::mesh::write::stage(&m, format, out, &mut staged)
        .map_err(|(p, e)| format!("mesh export to {} failed: {e}", p.display()))?;
    staged
        .commit()
        .map_err(|e| format!("mesh export to {} failed: {e}", out.display()))?;
    let name = out.file_name().map_or(out.display().to_string(), |n| {
        n.to_string_lossy().into_owned()
    });
    let shape = if report.checks.manifold {
        "closed, manifold"
    } else {
        "NOT manifold"
    };
    let before = (report.simplified_from())
        .map_or(String::new(), |n| format!(" (of {n} before simplifying)"));
    let grid = if report.coarsest < report.resolution {
        format!(
            "adaptive, {} to {} cells",
            report.coarsest, report.resolution
        )
    } else {
        format!("{} cells", report.resolution)
    };
    Ok(format!(
        "exported {name}: {} triangles{before}, {shape}, {grid} ({:.1} s)",
        report.triangles, report.seconds
    ))
}

fn render_png(
    scene: Scene,
    opts: RenderOptions,
    out: std::path::PathBuf,
    cancel: &AtomicBool,
) -> Result<String, String> {
    let mut job = ExportJob::new(scene, out.clone());
    job.opts = opts;
    match job.run(cancel) {
        Ok(done) => Ok(format!(
            "exported {} ({:.1} s)",
            out.display(),
            done.frame.stats.seconds
        )),
        Err(JobError::Cancelled) => Err("export cancelled".into()),
        Err(e) => Err(format!("export to {} failed: {e}", out.display())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_guide_has_the_export_aspect_and_fits() {
        for (view, export) in [
            ([800.0, 600.0], [640, 480]),
            ([1200.0, 500.0], [640, 480]),
            ([500.0, 900.0], [1920, 1080]),
        ] {
            let g = frame_guide(view, export);
            let aspect = export[0] as f32 / export[1] as f32;
            assert!((g[2] / g[3] - aspect).abs() < 1e-4 * aspect);
            assert!(g[0] >= 0.0 && g[1] >= 0.0);
            assert!(g[0] + g[2] <= view[0] + 1e-3 && g[1] + g[3] <= view[1] + 1e-3);
        }
    }

    #[test]
    fn the_export_camera_sees_the_guide() {
        // A ray through the guide's top edge in the view is the export's top ray: both
        // have the same tan of the angle above the view axis.
        let cam = Camera {
            eye: glam::DVec3::new(0.0, 0.0, 5.0),
            target: glam::DVec3::ZERO,
            up: glam::DVec3::Y,
            fov_y: Some(40.0),
        };
        let view = [1000.0, 600.0];
        let g = frame_guide(view, [640, 480]);
        let e = export_camera(&cam, view, [640, 480]);
        let t_view = (20f64).to_radians().tan() * (1.0 - 2.0 * g[1] as f64 / view[1] as f64);
        let t_export = (e.fov_y.unwrap() * 0.5).to_radians().tan();
        // The guide is laid out in f32 pixels: a few f32 roundings of values near 1.
        assert!((t_view - t_export).abs() < 1e-6, "{t_view} {t_export}");
    }
}
