//! The generated WGSL, checked without a device: naga parses and validates it for every node
//! kind alone, for random trees of up to 200 nodes and for every asset scene; it contains only
//! what a scene needs; and every node kind has its WGSL function and its CPU twin.

use zeno::compile::wgsl::{self, Code, FrameUniforms, LIBRARY, frame_wgsl, generate};
use zeno::compile::{Program, compile};
use zeno::scene::random::{Ids, random_node, random_tree};
use zeno::scene::{all_types, load_file};
use zeno::util::SplitMix64;

fn check(prog: &Program, lights: usize, what: &str) -> wgsl::Shader {
    for code in [Code::Looped, Code::Straight, Code::Culled, Code::Pruned] {
        let shader = wgsl::generate_as(prog, lights, code);
        if let Err(e) = wgsl::validate(&shader.source) {
            panic!("{what} ({code:?}): generated WGSL does not validate:\n{e}");
        }
        let len = wgsl::params_as(prog, code).len();
        match code {
            Code::Straight | Code::Culled => {
                assert_eq!(shader.param_len, len, "{what}: parameter layout")
            }
            // The uniform array is rounded up; the upload pads the parameters to it.
            Code::Looped | Code::Pruned => {
                assert!(shader.param_len >= len, "{what}: parameter layout")
            }
        }
    }
    generate(prog, lights)
}

#[test]
fn every_kind_alone_validates() {
    for ty in all_types() {
        let mut rng = SplitMix64::new(3);
        for lights in [0, 2] {
            let node = random_node(ty, &mut rng, &mut Ids(0));
            check(&compile(&node, 100.0), lights, ty);
        }
    }
}

#[test]
fn random_trees_up_to_200_nodes_validate() {
    let mut rng = SplitMix64::new(17);
    for i in 0..40 {
        let size = 1 + (i * 37) % 200;
        let tree = random_tree(size, &mut rng, &mut Ids(0));
        let prog = compile(&tree, 100.0);
        assert!(prog.nodes.len() <= 400);
        check(
            &prog,
            i % 3,
            &format!("random tree {i} ({} nodes)", prog.nodes.len()),
        );
    }
}

#[test]
fn asset_scenes_validate() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenes");
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let scene = load_file(&path).unwrap();
        let prog = compile(&scene.root, scene.render.max_distance());
        check(&prog, scene.lights().len(), &path.display().to_string());
    }
}

#[test]
fn a_shader_holds_only_what_its_scene_needs() {
    let sphere = compile(
        &random_node("sphere", &mut SplitMix64::new(1), &mut Ids(0)),
        100.0,
    );
    let plain = generate(&sphere, 0);
    for absent in [
        "noise",
        "fractal_noise",
        "sd_soft_objects_raw",
        "finish_shadow",
        "sd_box",
        "smin_pseudonorm",
    ] {
        assert!(
            !plain.blocks.iter().any(|b| b == absent),
            "{absent} in a lone sphere's shader"
        );
    }
    assert!(
        !plain.source.contains("for (var i = 0u; i < F.size.w"),
        "light loop without lights"
    );
    let lit = generate(&sphere, 1);
    assert!(lit.blocks.iter().any(|b| b == "finish_shadow"));
    let noisy = compile(
        &random_node("displace", &mut SplitMix64::new(1), &mut Ids(0)),
        100.0,
    );
    assert!(
        generate(&noisy, 0)
            .blocks
            .iter()
            .any(|b| b == "fractal_noise")
    );
    let soft = compile(
        &random_node("soft_objects", &mut SplitMix64::new(1), &mut Ids(0)),
        100.0,
    );
    assert!(
        generate(&soft, 0)
            .blocks
            .iter()
            .any(|b| b == "sd_soft_objects_raw")
    );
}

/// A union of `n` translated spheres and, every third child, a box.
fn union_of(n: usize) -> Program {
    let kids: Vec<String> = (0..n)
        .map(|i| {
            let leaf = if i % 3 == 0 {
                r#"{"type": "box", "half_extents": [0.2, 0.2, 0.2]}"#
            } else {
                r#"{"type": "sphere", "radius": 0.3}"#
            };
            format!(r#"{{"type": "transform", "translate": [{i}, 0, 0], "child": {leaf}}}"#)
        })
        .collect();
    let doc = format!(
        r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}},
            "root": {{"type": "union", "children": [{}]}}}}"#,
        kids.join(",")
    );
    let scene = zeno::scene::from_json_str(&doc, "union").unwrap();
    compile(&scene.root, 100.0)
}

#[test]
fn large_scenes_get_looped_code_whose_text_ignores_the_node_count() {
    let (a, b) = (union_of(140), union_of(160));
    assert_eq!(Code::for_program(&union_of(10)), Code::Culled);
    assert_eq!(Code::with_bounds(&union_of(10), false), Code::Straight);
    // A bounded scene gets the grid of pruned programs; the interpreter alone without.
    assert_eq!(Code::for_program(&a), Code::Pruned);
    assert_eq!(Code::unpruned(&a, true), Code::Looped);
    // Same kinds, different counts: the same pipeline while the parameters fit the same
    // power-of-two uniform array; the tree lives in the parameters.
    let looped = |p: &Program| wgsl::generate_as(p, 1, Code::Looped);
    let (sa, sb) = (looped(&a), looped(&b));
    assert_eq!(
        sa.param_len,
        sb.param_len,
        "{} and {} words",
        wgsl::params_as(&a, Code::Looped).len(),
        wgsl::params_as(&b, Code::Looped).len()
    );
    assert_eq!(sa.topology_hash, sb.topology_hash);
    assert_ne!(
        wgsl::params_as(&a, Code::Looped).len(),
        wgsl::params_as(&b, Code::Looped).len()
    );
    // The looped text does not grow with the scene; straight-line text does, by at least
    // a statement (over 20 characters) per node.
    let straight = |p: &Program| wgsl::generate_as(p, 1, Code::Straight).source.len();
    assert_eq!(sa.source.len(), sb.source.len());
    let grown = straight(&b) - straight(&a);
    assert!(
        grown >= 20 * (b.code.len() - a.code.len()),
        "{grown} characters"
    );
}

#[test]
fn programs_nested_beyond_the_interpreter_stack_stay_straight_line() {
    // Unions two deep per level, nested in their last child: every level pushes a frame.
    let mut text = String::from(r#"{"type": "sphere", "radius": 1}"#);
    let levels = wgsl::looped::MAX_FRAMES + 1;
    for _ in 0..levels {
        text = format!(
            r#"{{"type": "union", "children": [{{"type": "sphere", "radius": 0.5}}, {text}]}}"#
        );
    }
    let doc = format!(
        r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}, "root": {text}}}"#
    );
    let scene = zeno::scene::from_json_str(&doc, "deep").unwrap();
    let prog = compile(&scene.root, 100.0);
    assert!(prog.nodes.len() >= wgsl::looped::LOOPED_MIN_NODES);
    assert!(!wgsl::looped::fits(&prog));
    assert_eq!(Code::with_bounds(&prog, false), Code::Straight);
    // Culled code nests a block per level: naga must still take it.
    assert_eq!(Code::unpruned(&prog, true), Code::Culled);
    wgsl::validate(&generate(&prog, 1).source).expect("culled code validates");
    // One level less fits.
    let inner = compile(&scene.root.children()[1], 100.0);
    assert!(wgsl::looped::fits(&inner));
    // Nested in the first child instead (a left fold), each level pushes its frame after
    // that child: one frame deep, however long.
    let left = text_of_left_fold(levels * 4);
    let scene = zeno::scene::from_json_str(&left, "left").unwrap();
    let prog = compile(&scene.root, 100.0);
    assert_eq!(wgsl::looped::frame_depth(&prog), 1);
    assert_eq!(Code::with_bounds(&prog, false), Code::Looped);
    wgsl::validate(&generate(&prog, 1).source).expect("looped code validates");
}

fn text_of_left_fold(levels: usize) -> String {
    let mut text = String::from(r#"{"type": "sphere", "radius": 1}"#);
    for _ in 0..levels {
        text = format!(
            r#"{{"type": "union", "children": [{text}, {{"type": "sphere", "radius": 0.5}}]}}"#
        );
    }
    format!(
        r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}, "root": {text}}}"#
    )
}

#[test]
fn values_do_not_change_the_shader_but_structure_does() {
    let scene_a = zeno::scene::default_scene();
    let mut scene_b = scene_a.clone();
    // A value edit: the head's radius.
    let text = zeno::scene::to_json_string(&scene_b).replace("\"radius\": 0.5", "\"radius\": 0.61");
    scene_b = zeno::scene::from_json_str(&text, "edited").unwrap();
    let a = generate(&compile(&scene_a.root, 100.0), 2);
    let b = generate(&compile(&scene_b.root, 100.0), 2);
    assert_eq!(a.topology_hash, b.topology_hash);
    assert_ne!(
        wgsl::params(&compile(&scene_a.root, 100.0)),
        wgsl::params(&compile(&scene_b.root, 100.0))
    );
    // A structural edit: one more child.
    let text = zeno::scene::to_json_string(&scene_a).replacen(
        "\"children\": [",
        "\"children\": [{\"type\": \"sphere\", \"radius\": 0.2},",
        1,
    );
    let c = zeno::scene::from_json_str(&text, "grown").unwrap();
    assert_ne!(
        generate(&compile(&c.root, 100.0), 2).topology_hash,
        a.topology_hash
    );
}

#[test]
fn frame_uniforms_match_their_wgsl_twin() {
    let module = naga::front::wgsl::parse_str(&frame_wgsl()).unwrap();
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    let (handle, _) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some("Frame"))
        .unwrap();
    assert_eq!(
        layouter[handle].size as usize,
        std::mem::size_of::<FrameUniforms>()
    );
}

#[test]
fn every_kind_has_its_wgsl_function_and_its_cpu_twin() {
    let wgsl_src: String = LIBRARY.iter().map(|(_, s)| *s).collect();
    let eval_dir = concat!(env!("CARGO_MANIFEST_DIR"), "/src/eval");
    // The evaluator and what it shares with the compiler (src/basis.rs).
    let basis = concat!(env!("CARGO_MANIFEST_DIR"), "/src/basis.rs");
    let cpu_src: String = std::fs::read_dir(eval_dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .chain([basis.into()])
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect();
    // The registry's twins of every kind, and every primitive's distance function.
    let prims = zeno::compile::Prim::FUNCTIONS
        .iter()
        .map(|f| ("primitive", f));
    let twins = zeno::scene::KINDS
        .iter()
        .flat_map(|k| k.twins.iter().map(move |f| (k.name, f)))
        .chain(prims);
    for k in zeno::scene::KINDS {
        assert!(!k.twins.is_empty(), "{}: no twins in the registry", k.name);
    }
    for (ty, f) in twins {
        assert!(
            wgsl_src.contains(&format!("\nfn {f}(")),
            "{ty}: no WGSL fn {f}"
        );
        assert!(
            cpu_src.contains(&format!("fn {f}(")),
            "{ty}: no CPU twin fn {f}"
        );
    }
}

/// The binding table is what the generated WGSL declares: every row at its number with its
/// access, for both forms of the parameter buffer.
#[test]
fn binding_table_matches_the_generated_declarations() {
    use naga::{AddressSpace, StorageAccess};
    use zeno::compile::wgsl::{Access, BINDINGS};
    let small = compile(&zeno::scene::asset_scene("sphere").unwrap().root, 100.0);
    // A flat union large enough for storage parameters.
    let kids: Vec<String> = (0..2000)
        .map(|i| format!(r#"{{"type": "transform", "translate": [{i}, 0, 0], "child": {{"type": "sphere", "radius": 0.5}}}}"#))
        .collect();
    let doc = format!(
        r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0]}}, "root": {{"type": "union", "children": [{}]}}}}"#,
        kids.join(", ")
    );
    let big = compile(
        &zeno::scene::from_json_str(&doc, "big").unwrap().root,
        100.0,
    );
    let mut forms = 0;
    for prog in [small, big] {
        let shader = generate(&prog, 1);
        forms += if shader.uniform_params { 1 } else { 2 };
        let module = wgsl::validate(&shader.source).unwrap();
        for b in BINDINGS {
            let (_, var) = module
                .global_variables
                .iter()
                .find(|(_, v)| {
                    v.binding
                        .as_ref()
                        .is_some_and(|r| r.binding == b.bind as u32)
                })
                .unwrap_or_else(|| panic!("binding {} ({}) not declared", b.bind as u32, b.var));
            let read_only = StorageAccess::LOAD;
            let read_write = StorageAccess::LOAD | StorageAccess::STORE;
            let ok = match (b.access, var.space) {
                (Access::Read, AddressSpace::Storage { access }) => access == read_only,
                (Access::ReadWrite, AddressSpace::Storage { access }) => access == read_write,
                (Access::Params, AddressSpace::Uniform) => shader.uniform_params,
                (Access::Params, AddressSpace::Storage { access }) => {
                    !shader.uniform_params && access == read_only
                }
                _ => false,
            };
            assert!(
                ok,
                "binding {}: {:?} declared as {:?}",
                b.var, b.access, var.space
            );
        }
        assert_eq!(
            module
                .global_variables
                .iter()
                .filter(|(_, v)| v.binding.is_some())
                .count(),
            BINDINGS.len()
        );
    }
    assert_eq!(forms, 3, "both parameter forms were checked");
}

/// Every field of every named layout is written by the upload: a node's slots start as NaN,
/// so a forgotten field would reach the buffer as NaN.
#[test]
fn every_layout_field_is_uploaded() {
    for ty in all_types() {
        for seed in 0..8 {
            let node = random_node(ty, &mut SplitMix64::new(seed), &mut Ids(0));
            let prog = compile(&node, 100.0);
            for code in [Code::Straight, Code::Culled, Code::Looped] {
                let p = wgsl::params_as(&prog, code);
                assert!(
                    p.iter().all(|x| !x.is_nan()),
                    "{ty} ({code:?}): a NaN parameter"
                );
            }
        }
    }
}

/// A left-deep fold of `n` smooth unions of moved spheres, as the molecule is written.
fn blend_chain(n: usize) -> Program {
    let mut chain = String::from(r#"{"type": "sphere", "radius": 0.2}"#);
    for i in 0..n {
        chain = format!(
            r#"{{"type": "blend", "mode": "polynomial", "op": "union", "radius": 0.05, "children": [{chain}, {{"type": "transform", "translate": [{i}, 0, 0], "child": {{"type": "sphere", "radius": 0.12}}}}]}}"#
        );
    }
    let doc = format!(
        r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}, "root": {chain}}}"#
    );
    let scene = zeno::scene::from_json_str(&doc, "chain").unwrap();
    compile(&scene.root, 100.0)
}

/// Placed primitives are runs' members: each costs the interpreter one iteration of the
/// inner loop, not an enter, a leaf and an exit event of the whole loop body (lavapipe
/// executes every case of that body at every event).
#[test]
fn placed_primitives_cost_one_loop_iteration_each() {
    use zeno::compile::wgsl::looped::loop_cost;
    for n in [10, 200] {
        // The root's enter and exit (each with one masked inner iteration), the run and
        // its members.
        assert_eq!(loop_cost(&union_of(n)), 2 * 2 + 1 + n, "union of {n}");
        // The first sphere is a run of one, the n links one chain.
        assert_eq!(loop_cost(&blend_chain(n)), 2 + 1 + n, "chain of {n}");
        let shader = wgsl::generate_as(&blend_chain(n), 1, Code::Looped);
        wgsl::validate(&shader.source).unwrap();
    }
}
