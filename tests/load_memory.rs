//! The scene loader's peak heap per triangle, counted by dhat's allocator (allocation
//! bytes are deterministic, unlike time or RSS) while a generated tree loads. One test in
//! this binary: the counting allocator is global to it.

use detp::generate::tree::{tree_scene, TreeSettings};
use detp::scene::{load, LoadOptions, Scene};
use std::mem::size_of;

#[global_allocator]
static ALLOC: dhat::Alloc = dhat::Alloc;

/// Bytes of the arrays a loaded scene must hold: per vertex a position, a normal and
/// whatever attributes it has; per triangle its indices and material.
fn array_bytes(scene: &Scene) -> usize {
    scene.positions.len() * size_of::<glam::Vec3>()
        + scene.normals.len() * size_of::<glam::Vec3>()
        + scene.texcoords.len() * size_of::<[glam::Vec2; 2]>()
        + scene.colors.len() * size_of::<glam::Vec4>()
        + scene.triangles.len() * size_of::<[u32; 3]>()
        + scene.triangle_materials.len() * size_of::<u32>()
}

#[test]
fn loading_a_tree_peaks_below_the_file_and_one_and_a_half_scenes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tree.glb");
    let doc = tree_scene(&TreeSettings {
        triangles: 200_000,
        seed: 4,
    })
    .unwrap();
    doc.write(&path).unwrap();
    let file_bytes = std::fs::metadata(&path).unwrap().len() as usize;

    // Counts from here on: the document above is not the loader's.
    let profiler = dhat::Profiler::builder()
        .file_name("/tmp/mem/dhat-heap.json")
        .build();
    let before = dhat::HeapStats::get().curr_bytes;
    let scene = load(&path, &LoadOptions::default()).unwrap();
    let stats = dhat::HeapStats::get();
    drop(profiler);
    let peak = stats.max_bytes - before;
    let held = stats.curr_bytes - before;

    // The scene is the generator's triangles, flat-shaded: the loader's truth.
    let report = &scene.report;
    assert_eq!(report.degenerate_triangles + report.non_finite_triangles, 0);
    assert!(scene.instanced.is_empty() && scene.texcoords.is_empty() && scene.colors.is_empty());
    let generated: usize = doc.meshes.iter().map(|m| m.indices.len() / 3).sum();
    assert_eq!(scene.triangles.len(), generated);
    assert_eq!(scene.normals.len(), scene.positions.len());
    let scale = f64::from(scene.extent());
    for mesh in &doc.meshes {
        let own: Vec<usize> = (0..scene.triangles.len())
            .filter(|&t| scene.triangle_materials[t] as usize == mesh.material)
            .collect();
        assert_eq!(own.len(), mesh.indices.len() / 3, "mesh {}", mesh.name);
        for (&t, corners) in own.iter().zip(mesh.indices.chunks_exact(3)) {
            for (&v, &i) in scene.triangles[t].iter().zip(corners) {
                let loaded = scene.origin + scene.positions[v as usize].as_dvec3();
                let written = doc.origin + mesh.positions[i as usize].as_dvec3();
                assert!(
                    loaded.distance(written) <= 1e-6 * scale,
                    "mesh {} triangle {t}: {loaded} is not {written}",
                    mesh.name
                );
            }
        }
    }
    // A vertex is shared only by triangles within 1° of the first facing it took, so its
    // area-weighted normal is within 2° of each of theirs.
    let within = 2.05f64.to_radians().cos();
    for t in 0..scene.triangles.len() as u32 {
        let (_, facing) = scene.triangle_area_normal(t);
        for &v in &scene.triangles[t as usize] {
            let n = scene.normals[v as usize].as_dvec3();
            assert!((n.length() - 1.0).abs() < 1e-6);
            assert!(
                n.dot(facing.as_dvec3()) > within,
                "triangle {t} vertex {v}: normal {n} is not its facing {facing}"
            );
        }
    }
    assert!(
        scene.positions.len() > scene.triangles.len() && scene.positions.len() <= 3 * generated
    );

    // What is left is the scene's arrays (no spare capacity, nothing else kept) and its
    // small parts: names, materials, lights, cameras.
    let arrays = array_bytes(&scene);
    assert!(
        (arrays..arrays + 64 * 1024).contains(&held),
        "the scene holds {held} B of heap; its arrays are {arrays} B"
    );
    // At its peak, while the largest primitive's vertices are read, the loader holds the
    // file's bytes, the f64 world positions gathered so far (24 B a vertex: as much as the
    // scene's f32 positions and normals together), the primitive's f32 positions as read
    // (12 B a vertex: half that) and its indices (12 B a triangle, less than the 16 B the
    // scene holds per triangle): within the file and 1.5 scenes. Holding the file twice,
    // f64 normals or any array in two forms at once goes past it.
    let bound = file_bytes + arrays * 3 / 2;
    let triangles = scene.triangles.len() as f64;
    eprintln!(
        "{} triangles, {} vertices: file {file_bytes} B, scene arrays {arrays} B; peak {peak} B \
         ({:.1} B a triangle, {:.1} without the file), bound {bound} B",
        scene.triangles.len(),
        scene.positions.len(),
        peak as f64 / triangles,
        (peak - file_bytes) as f64 / triangles,
    );
    assert!(
        peak <= bound,
        "loading peaked at {peak} B of heap, more than the file ({file_bytes} B) and 1.5 × the \
         scene's arrays ({arrays} B)"
    );
}
