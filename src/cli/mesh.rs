//! `zeno mesh`: the scene's solid as a closed, manifold triangle mesh, and its report.

use super::{Failure, MeshArgs, bad_input, check_output, load_scene};
use crate::mesh::{self, MAX_RESOLUTION, MeshError, Options, write::Format};

/// `--tolerance` alone meshes adaptively (`mesh::bisect`) from 32 cells per side to 1024:
/// the finer cells only where the triangles need them. (Uniform grids refined by doubling
/// from 64 took three passes and 1.16 M triangles for the molecule where the adaptive mesh
/// takes one and 311 k; a box's creases drove them to 1024 everywhere.)
const COARSEST: u32 = 32;
const REFINE_TO: u32 = 1024;

pub(super) fn run(a: &MeshArgs) -> Result<(), Failure> {
    let scene = load_scene(Some(&a.scene))?;
    let format = Format::of(&a.output)
        .map_err(|e| bad_input(format!("{}: --output: {e}", a.output.display())))?;
    check_output(&a.output, "--output")?;
    if let Some(p) = &a.report {
        check_output(p, "--report")?;
    }
    let resolution = a.resolution.unwrap_or(128);
    if !(2..=MAX_RESOLUTION).contains(&resolution) {
        return Err(bad_input(format!(
            "--resolution: must be in [2, {MAX_RESOLUTION}] (got {resolution})"
        )));
    }
    if let Some(t) = a.tolerance
        && !(t > 0.0 && t.is_finite())
    {
        return Err(bad_input(format!("--tolerance: must be > 0 (got {t})")));
    }
    if a.max_triangles == Some(0) {
        return Err(bad_input("--max-triangles: must be >= 1"));
    }
    let mut prog = crate::compile::compile(&scene.root, scene.render.max_distance());
    if a.bounded_only {
        prog = mesh::bounded_part(&prog).ok_or_else(|| {
            bad_input(format!(
                "{}: root: nothing bounded to mesh once the unbounded children are left out",
                a.scene.display()
            ))
        })?;
    }
    // With a tolerance alone, the mesh is refined until the triangles' centres lie within it.
    let refine = a.tolerance.is_some() && a.resolution.is_none();
    let mut res = if refine { REFINE_TO } else { resolution };
    let (m, report) = loop {
        // The default tolerance follows the cell side.
        let mut opts = Options::at(&prog, res);
        if let Some(t) = a.tolerance {
            opts.tolerance = t;
        }
        // `--simplify` and `--no-simplify` override each other: the last one given holds.
        opts.simplify = a.simplify || !a.no_simplify;
        if let Some(c) = a.coarsest.or(refine.then_some(COARSEST)) {
            opts.coarsest = c.clamp(2, res);
        }
        let got = mesh::mesh(&prog, opts);
        let (m, report) = got.map_err(|e| match e {
            MeshError::Unbounded => bad_input(format!(
                "{}: root: the solid is unbounded (a plane or an infinite shape reaches to \
                 infinity); a mesh needs a bounded solid (--bounded-only leaves out a root \
                 union's unbounded children, such as a ground plane)",
                a.scene.display()
            )),
            MeshError::Cancelled => Failure {
                code: 1,
                message: "mesh: cancelled".into(),
            },
        })?;
        match a.max_triangles {
            Some(most) if report.triangles > most && res > 2 => res = (res / 2).max(2),
            _ => break (m, report),
        }
    };
    if let Some(most) = a.max_triangles
        && report.triangles > most
    {
        return Err(Failure {
            code: 1,
            message: format!(
                "mesh: {} triangles at the coarsest resolution, over --max-triangles {most}",
                report.triangles
            ),
        });
    }
    let mut staged = crate::export::atomic::Staged::default();
    let write = |e: std::io::Error, p: &std::path::Path| Failure {
        code: 1,
        message: format!("{}: cannot write: {e}", p.display()),
    };
    mesh::write::stage(&m, format, &a.output, &mut staged).map_err(|(p, e)| write(e, &p))?;
    if let Some(p) = &a.report {
        let text = serde_json::to_string_pretty(&report.json()).unwrap_or_default();
        staged.stage(p, text.as_bytes()).map_err(|e| write(e, p))?;
    }
    staged.commit().map_err(|e| write(e, &a.output))?;
    println!("{}: {}", a.output.display(), report.text());
    if refine && report.max_centre_f > report.tolerance {
        println!(
            "(the triangles' centres are within {:.3e}, over --tolerance, at {} cells per side: \
             --max-triangles or the {REFINE_TO}-cell limit stopped the refinement; sharpened \
             creases may keep a chamfer)",
            report.max_centre_f, report.resolution
        );
    }
    Ok(())
}
