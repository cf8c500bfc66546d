//! Tests of the VTK writers: write to a temporary folder, read back with vtkio.

use super::*;
use vtkio::model::Piece;

fn read_polydata(path: &Path) -> PolyDataPiece {
    let vtk = Vtk::import(path).unwrap_or_else(|e| panic!("cannot read {path:?}: {e}"));
    match vtk.data {
        DataSet::PolyData { mut pieces, .. } => match pieces.remove(0) {
            Piece::Inline(p) => *p,
            other => panic!("expected an inline piece, got {other:?}"),
        },
        other => panic!("expected PolyData, got {other:?}"),
    }
}

fn array<'a>(attrs: &'a [Attribute], name: &str) -> &'a IOBuffer {
    attrs
        .iter()
        .find_map(|a| match a {
            Attribute::DataArray(d) if d.name == name => Some(&d.data),
            _ => None,
        })
        .unwrap_or_else(|| panic!("array {name} missing"))
}

fn frame(n: usize) -> ParticleFrame {
    let f = |i: usize, k: f64| [i as f64 * k, -(i as f64) * k, 0.005 + i as f64 * 1e-3];
    ParticleFrame {
        time_s: 0.5,
        ids: (0..n as u32).map(|i| 100 + i).collect(),
        positions: (0..n).map(|i| f(i, 0.01)).collect(),
        radii: (0..n).map(|i| 0.0049 + i as f64 * 1e-5).collect(),
        velocities: (0..n).map(|i| f(i, 0.1)).collect(),
        angular_velocities: (0..n).map(|i| f(i, 2.0)).collect(),
        materials: (0..n as u16).map(|i| i % 2).collect(),
    }
}

#[test]
fn particles_round_trip_with_named_arrays() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("particles_0000.vtp");
    let f = frame(7);
    write_particles_vtp(&path, &f).unwrap();
    let p = read_polydata(&path);
    assert_eq!(p.num_points(), 7);
    assert_eq!(p.num_verts(), 7);
    assert_eq!(p.points, IOBuffer::F64(flatten(&f.positions)));
    let point = &p.data.point;
    assert_eq!(array(point, "id"), &IOBuffer::U32(f.ids.clone()));
    assert_eq!(array(point, "radius"), &IOBuffer::F64(f.radii.clone()));
    let diameters: Vec<f64> = f.radii.iter().map(|r| 2.0 * r).collect();
    assert_eq!(array(point, "diameter"), &IOBuffer::F64(diameters));
    assert_eq!(
        array(point, "velocity"),
        &IOBuffer::F64(flatten(&f.velocities))
    );
    let w = flatten(&f.angular_velocities);
    assert_eq!(array(point, "angular_velocity"), &IOBuffer::F64(w));
    assert_eq!(
        array(point, "material"),
        &IOBuffer::U16(f.materials.clone())
    );
}

#[test]
fn an_empty_frame_is_a_valid_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.vtp");
    write_particles_vtp(&path, &ParticleFrame::default()).unwrap();
    assert_eq!(read_polydata(&path).num_points(), 0);
}

#[test]
fn bad_particle_data_is_rejected_with_path_and_array() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.vtp");
    let mut f = frame(3);
    f.materials.pop();
    let err = write_particles_vtp(&path, &f).unwrap_err().to_string();
    assert!(
        err.contains("bad.vtp") && err.contains("materials"),
        "{err}"
    );
    let mut f = frame(3);
    f.velocities[1][2] = f64::NAN;
    let err = write_particles_vtp(&path, &f).unwrap_err().to_string();
    assert!(err.contains("velocities[1]"), "{err}");
    let wrong_ext = dir.path().join("particles.vtu");
    let err = write_particles_vtp(&wrong_ext, &frame(2))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains(".vtp") && err.contains("particles.vtu"),
        "{err}"
    );
    assert!(!path.exists() && !wrong_ext.exists());
}

fn lifter() -> Plate {
    Plate {
        points: vec![[0.25, 0.0], [0.2, 0.0], [0.2, -0.05]],
        thickness: 0.002,
    }
}

#[test]
fn walls_have_shell_end_walls_and_plate_boxes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("walls.vtp");
    let walls = WallGeometry {
        drum_radius: 0.25,
        drum_length: 0.15,
        plates: vec![lifter()],
    };
    write_walls_vtp(&path, &walls).unwrap();
    let p = read_polydata(&path);
    let n = SHELL_SEGMENTS;
    // Two rings of the drum plus 8 box corners for each of the 2 lifter segments.
    assert_eq!(p.num_points(), 2 * n + 2 * 8);
    assert_eq!(p.num_polys(), n + 2 + 2 * 6);
    let parts = match array(&p.data.cell, "part") {
        IOBuffer::U32(v) => v.clone(),
        other => panic!("part should be u32, got {other:?}"),
    };
    let count = |part: u32| parts.iter().filter(|&&q| q == part).count();
    assert_eq!(count(PART_SHELL), n);
    assert_eq!((count(PART_FRONT_WALL), count(PART_BACK_WALL)), (1, 1));
    assert_eq!(count(PART_FIRST_PLATE), 12);
    let IOBuffer::F64(xyz) = &p.points else {
        panic!("points should be f64");
    };
    let pts: Vec<&[f64]> = xyz.chunks(3).collect();
    for q in &pts[..2 * n] {
        assert!((q[0].hypot(q[1]) - 0.25).abs() < 1e-12, "shell point {q:?}");
        assert!(q[2] == 0.0 || q[2] == 0.15);
    }
    // First box: the radial leg from x = 0.25 to 0.2 at y = +-1 mm.
    let first_box = &pts[2 * n..2 * n + 8];
    for q in first_box {
        assert!((q[1].abs() - 0.001).abs() < 1e-12 && (0.2..=0.25).contains(&q[0]));
    }
    let (connectivity, offsets) = p.polys.clone().unwrap().into_xml();
    assert_eq!(offsets.last().copied(), Some(connectivity.len() as u64));
    assert!(connectivity.iter().all(|&i| (i as usize) < pts.len()));
}

#[test]
fn invalid_walls_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("walls.vtp");
    let mut walls = WallGeometry {
        drum_radius: 0.25,
        drum_length: 0.0,
        plates: vec![],
    };
    let err = write_walls_vtp(&path, &walls).unwrap_err().to_string();
    assert!(
        err.contains("drum_length") && err.contains("walls.vtp"),
        "{err}"
    );
    walls.drum_length = 0.15;
    walls.plates.push(Plate {
        points: vec![[0.0, 0.0]],
        thickness: f64::NAN,
    });
    let err = write_walls_vtp(&path, &walls).unwrap_err().to_string();
    assert!(
        err.contains("plate 0") && err.contains("thickness"),
        "{err}"
    );
}

#[test]
fn pvd_lists_entries_in_time_order() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("particles.pvd");
    let entries = vec![
        (0.2, "p_0002.vtp".to_string()),
        (0.0, "p_0000.vtp".to_string()),
        (0.1, "p_0001.vtp".to_string()),
        (0.3, "a&b.vtp".to_string()),
    ];
    write_collection_pvd(&path, &entries).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("type=\"Collection\""));
    let files: Vec<&str> = text
        .lines()
        .filter_map(|l| l.split("file=\"").nth(1))
        .map(|rest| rest.split('"').next().unwrap())
        .collect();
    assert_eq!(
        files,
        ["p_0000.vtp", "p_0001.vtp", "p_0002.vtp", "a&amp;b.vtp"]
    );
    let times: Vec<f64> = text
        .lines()
        .filter_map(|l| l.split("timestep=\"").nth(1))
        .map(|rest| rest.split('"').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(times, [0.0, 0.1, 0.2, 0.3]);
    let err = write_collection_pvd(&path, &[(f64::NAN, "x.vtp".to_string())]).unwrap_err();
    assert!(err.to_string().contains("x.vtp"));
}

#[test]
fn zero_length_plate_segment_gives_a_square_box() {
    let mut mesh = Mesh::default();
    add_plate_box(&mut mesh, [0.1, 0.1], [0.1, 0.1], 0.002, 0.15, 3);
    assert_eq!(mesh.points.len(), 8);
    assert_eq!(mesh.parts, vec![3; 6]);
    for q in &mesh.points {
        assert!((q[0] - 0.1).abs() <= 0.001 + 1e-15 && (q[1] - 0.1).abs() <= 0.001 + 1e-15);
    }
}
