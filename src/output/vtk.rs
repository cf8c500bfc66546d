//! ParaView output: XML PolyData (`.vtp`) snapshots of the particles and of the walls, and a
//! `.pvd` collection per time series.
//!
//! Everything is in metres (velocities m/s, angular velocities rad/s), world frame: drum axis
//! along z, front wall at z = 0, back wall at z = L, gravity -y. Arrays are written as base64
//! binary (uncompressed), float64 unless stated.
//!
//! To see the particles as spheres in ParaView: open the `.pvd`, add a Glyph filter with
//! Glyph Type = Sphere, Orientation off, Scale Array = `diameter` and Scale Factor = 1 (the
//! sphere source has radius 0.5), or Scale Array = `radius` with Scale Factor = 2.

use std::path::{Path, PathBuf};

use vtkio::model::{
    Attribute, Attributes, ByteOrder, DataSet, IOBuffer, PolyDataPiece, Version, VertexNumbers, Vtk,
};

use super::geometry::Plate;

/// Number of segments of the cylinder shell and end-wall polygons.
pub const SHELL_SEGMENTS: usize = 120;

/// Cell data `part` of the wall file: shell 0, front wall 1, back wall 2, plate k is 3 + k.
pub const PART_SHELL: u32 = 0;
/// See [`PART_SHELL`].
pub const PART_FRONT_WALL: u32 = 1;
/// See [`PART_SHELL`].
pub const PART_BACK_WALL: u32 = 2;
/// See [`PART_SHELL`]; plate k (in `WallGeometry::plates` order) has part `PART_FIRST_PLATE + k`.
pub const PART_FIRST_PLATE: u32 = 3;

/// One particle snapshot; all vectors have one entry per particle.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ParticleFrame {
    /// Simulated time, s (goes into the `.pvd`, not into the `.vtp`).
    pub time_s: f64,
    /// Particle ids.
    pub ids: Vec<u32>,
    /// Centres, m.
    pub positions: Vec<[f64; 3]>,
    /// Radii, m.
    pub radii: Vec<f64>,
    /// Velocities, m/s.
    pub velocities: Vec<[f64; 3]>,
    /// Angular velocities, rad/s.
    pub angular_velocities: Vec<[f64; 3]>,
    /// Material indices.
    pub materials: Vec<u16>,
}

/// The walls of a drum at one instant, metres, world frame.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct WallGeometry {
    /// Inner shell radius, m.
    pub drum_radius: f64,
    /// Drum length along z, m.
    pub drum_length: f64,
    /// Lifters and cross arms at the current rotation, extruded over the whole length.
    pub plates: Vec<Plate>,
}

/// Failure to write a VTK or PVD file; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum VtkError {
    /// The data cannot be written as given.
    #[error("cannot write {path}: {what}")]
    InvalidData { path: PathBuf, what: String },
    /// vtkio failed to build or write the file.
    #[error("cannot write VTK file {path}: {source}")]
    Vtk {
        path: PathBuf,
        source: Box<vtkio::Error>,
    },
    /// The file could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Writes a particle snapshot as PolyData: one point per particle with a vertex cell, and
/// point data `id` (u32), `radius` (m, active scalars), `diameter` (m), `velocity` (m/s,
/// active vectors), `angular_velocity` (rad/s) and `material` (u16). `path` must end in `.vtp`.
pub fn write_particles_vtp(path: &Path, frame: &ParticleFrame) -> Result<(), VtkError> {
    check_particles(path, frame)?;
    let n = frame.ids.len();
    let point_data = vec![
        Attribute::generic("id", 1).with_data(frame.ids.clone()),
        Attribute::scalars("radius", 1).with_data(frame.radii.clone()),
        Attribute::generic("diameter", 1)
            .with_data(frame.radii.iter().map(|r| 2.0 * r).collect::<Vec<f64>>()),
        Attribute::vectors("velocity").with_data(flatten(&frame.velocities)),
        Attribute::generic("angular_velocity", 3).with_data(flatten(&frame.angular_velocities)),
        Attribute::generic("material", 1).with_data(frame.materials.clone()),
    ];
    let piece = PolyDataPiece {
        points: IOBuffer::F64(flatten(&frame.positions)),
        verts: Some(VertexNumbers::XML {
            connectivity: (0..n as u64).collect(),
            offsets: (1..=n as u64).collect(),
        }),
        data: Attributes {
            point: point_data,
            cell: Vec::new(),
        },
        ..Default::default()
    };
    export(path, piece, "drumcal particles")
}

/// Writes the walls as PolyData polygons: the shell as `SHELL_SEGMENTS` quads between z = 0
/// and z = L, the front (z = 0) and back (z = L) walls as one polygon each, and every plate
/// segment as a box of its thickness (4 side quads and 2 end quads) extruded over the length.
/// Cell data `part` (u32) tells them apart, see [`PART_SHELL`]. `path` must end in `.vtp`.
pub fn write_walls_vtp(path: &Path, walls: &WallGeometry) -> Result<(), VtkError> {
    check_walls(path, walls)?;
    let mut mesh = Mesh::default();
    add_drum(&mut mesh, walls.drum_radius, walls.drum_length);
    for (k, plate) in walls.plates.iter().enumerate() {
        let part = PART_FIRST_PLATE + k as u32;
        for (a, b) in plate.segments() {
            add_plate_box(&mut mesh, a, b, plate.thickness, walls.drum_length, part);
        }
    }
    let piece = PolyDataPiece {
        points: IOBuffer::F64(flatten(&mesh.points)),
        polys: Some(VertexNumbers::XML {
            connectivity: mesh.connectivity,
            offsets: mesh.offsets,
        }),
        data: Attributes {
            point: Vec::new(),
            cell: vec![Attribute::generic("part", 1).with_data(mesh.parts)],
        },
        ..Default::default()
    };
    export(path, piece, "drumcal walls")
}

/// Writes a ParaView collection listing `entries` = (time in s, file name relative to the
/// `.pvd`'s folder), sorted by time (stable for equal times), so the series opens as one
/// animated data set.
pub fn write_collection_pvd(path: &Path, entries: &[(f64, String)]) -> Result<(), VtkError> {
    if let Some((t, file)) = entries.iter().find(|(t, _)| !t.is_finite()) {
        return Err(invalid(path, format!("time {t} of {file} is not finite")));
    }
    let mut sorted: Vec<&(f64, String)> = entries.iter().collect();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut xml = String::from(
        "<?xml version=\"1.0\"?>\n\
         <VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n\
         \x20 <Collection>\n",
    );
    for (t, file) in sorted {
        xml.push_str(&format!(
            "    <DataSet timestep=\"{t}\" group=\"\" part=\"0\" file=\"{}\"/>\n",
            xml_escape(file)
        ));
    }
    xml.push_str("  </Collection>\n</VTKFile>\n");
    super::safe::write_atomic(path, xml.as_bytes()).map_err(|e| VtkError::Io {
        path: path.to_path_buf(),
        source: e.source,
    })
}

fn export(path: &Path, piece: PolyDataPiece, title: &str) -> Result<(), VtkError> {
    if path.extension().and_then(|e| e.to_str()) != Some("vtp") {
        return Err(invalid(
            path,
            "PolyData needs the extension .vtp".to_string(),
        ));
    }
    let vtk = Vtk {
        version: Version::new((1, 0)),
        title: title.to_string(),
        byte_order: ByteOrder::LittleEndian,
        data: DataSet::inline(piece),
        file_path: None,
    };
    // Into memory (what `export` writes for a .vtp), then written atomically.
    let mut bytes = Vec::new();
    vtk.write_xml(&mut bytes).map_err(|source| VtkError::Vtk {
        path: path.to_path_buf(),
        source: Box::new(source),
    })?;
    super::safe::write_atomic(path, &bytes).map_err(|e| VtkError::Io {
        path: path.to_path_buf(),
        source: e.source,
    })
}

fn invalid(path: &Path, what: String) -> VtkError {
    VtkError::InvalidData {
        path: path.to_path_buf(),
        what,
    }
}

/// Equal array lengths, finite values and positive radii; the error names `path` and the array.
fn check_particles(path: &Path, f: &ParticleFrame) -> Result<(), VtkError> {
    let n = f.ids.len();
    let lengths = [
        ("positions", f.positions.len()),
        ("radii", f.radii.len()),
        ("velocities", f.velocities.len()),
        ("angular_velocities", f.angular_velocities.len()),
        ("materials", f.materials.len()),
    ];
    if let Some((name, len)) = lengths.iter().find(|(_, len)| *len != n) {
        return Err(invalid(
            path,
            format!("{name} has {len} entries but ids has {n}"),
        ));
    }
    let vectors = [
        ("positions", &f.positions),
        ("velocities", &f.velocities),
        ("angular_velocities", &f.angular_velocities),
    ];
    for (name, values) in vectors {
        if let Some(i) = values.iter().position(|v| v.iter().any(|c| !c.is_finite())) {
            return Err(invalid(
                path,
                format!("{name}[{i}] is not finite: {:?}", values[i]),
            ));
        }
    }
    if let Some(i) = f.radii.iter().position(|r| !(r.is_finite() && *r > 0.0)) {
        return Err(invalid(
            path,
            format!("radii[{i}] must be finite and > 0 m, got {}", f.radii[i]),
        ));
    }
    Ok(())
}

/// Positive finite drum sizes and drawable plates; the error names `path` and the value.
fn check_walls(path: &Path, w: &WallGeometry) -> Result<(), VtkError> {
    for (name, value) in [
        ("drum_radius", w.drum_radius),
        ("drum_length", w.drum_length),
    ] {
        if !(value.is_finite() && value > 0.0) {
            return Err(invalid(
                path,
                format!("{name} must be finite and > 0 m, got {value}"),
            ));
        }
    }
    for (k, plate) in w.plates.iter().enumerate() {
        if let Some(problem) = plate.problem() {
            return Err(invalid(path, format!("plate {k}: {problem}")));
        }
    }
    Ok(())
}

/// Polygons under construction: points, XML connectivity/offsets and one `part` per cell.
#[derive(Default)]
struct Mesh {
    points: Vec<[f64; 3]>,
    connectivity: Vec<u64>,
    offsets: Vec<u64>,
    parts: Vec<u32>,
}

impl Mesh {
    /// Appends points and returns the index of the first.
    fn add_points(&mut self, pts: impl IntoIterator<Item = [f64; 3]>) -> u64 {
        let first = self.points.len() as u64;
        self.points.extend(pts);
        first
    }

    fn add_polygon(&mut self, vertices: impl IntoIterator<Item = u64>, part: u32) {
        self.connectivity.extend(vertices);
        self.offsets.push(self.connectivity.len() as u64);
        self.parts.push(part);
    }
}

/// Shell quads and the two end-wall polygons, sharing the two rings of points (z = 0, z = L).
fn add_drum(mesh: &mut Mesh, radius: f64, length: f64) {
    let n = SHELL_SEGMENTS as u64;
    let ring = |z: f64| {
        (0..SHELL_SEGMENTS).map(move |i| {
            let a = i as f64 * std::f64::consts::TAU / SHELL_SEGMENTS as f64;
            [radius * a.cos(), radius * a.sin(), z]
        })
    };
    let front = mesh.add_points(ring(0.0));
    let back = mesh.add_points(ring(length));
    for i in 0..n {
        let j = (i + 1) % n;
        mesh.add_polygon([front + i, front + j, back + j, back + i], PART_SHELL);
    }
    mesh.add_polygon((0..n).map(|i| front + i), PART_FRONT_WALL);
    mesh.add_polygon((0..n).rev().map(|i| back + i), PART_BACK_WALL);
}

/// A box of width `thickness` around the segment [a, b] in (x, y), from z = 0 to z = L
/// (a zero-length segment gives a square of side `thickness`).
fn add_plate_box(
    mesh: &mut Mesh,
    a: [f64; 2],
    b: [f64; 2],
    thickness: f64,
    length: f64,
    part: u32,
) {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len = dx.hypot(dy);
    let h = 0.5 * thickness;
    // Unit direction along the segment and its normal; x for a zero-length segment.
    let (ex, ey) = if len > 0.0 {
        (dx / len, dy / len)
    } else {
        (1.0, 0.0)
    };
    let (ax, ay) = if len > 0.0 {
        (a[0], a[1])
    } else {
        (a[0] - h, a[1])
    };
    let (bx, by) = if len > 0.0 {
        (b[0], b[1])
    } else {
        (a[0] + h, a[1])
    };
    let (nx, ny) = (-ey * h, ex * h);
    let corners = [
        [ax + nx, ay + ny],
        [bx + nx, by + ny],
        [bx - nx, by - ny],
        [ax - nx, ay - ny],
    ];
    let first = mesh.add_points(
        [0.0, length]
            .into_iter()
            .flat_map(|z| corners.map(|[x, y]| [x, y, z])),
    );
    for k in 0..4u64 {
        let m = (k + 1) % 4;
        mesh.add_polygon([first + k, first + m, first + 4 + m, first + 4 + k], part);
    }
    mesh.add_polygon((0..4).map(|k| first + k), part);
    mesh.add_polygon((0..4).rev().map(|k| first + 4 + k), part);
}

fn flatten(v: &[[f64; 3]]) -> Vec<f64> {
    v.iter().flatten().copied().collect()
}

/// Escapes the five XML special characters for an attribute value.
fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&apos;")
}

#[cfg(test)]
#[path = "vtk_tests.rs"]
mod tests;
