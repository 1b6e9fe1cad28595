//! Meshes, STL import (binary and ASCII, bad input), signed-distance fields
//! against analytic distances, and mesh-based contact against the analytic
//! elastic-foundation solution on the same shape.

use nalgebra::{Rotation3, Vector3};
use sim_backend::knee::full::contact::{self, ContactSurface, Friction, LocalModels};
use sim_backend::knee::full::foundation::Foundation;
use sim_backend::mesh::{FemurDims, ImplantDims, SignedDistanceField, StlError, TriMesh, read_stl_bytes};

fn binary_stl(tris: &[[[f32; 3]; 3]]) -> Vec<u8> {
    let mut b = vec![0u8; 80];
    b.extend_from_slice(&(tris.len() as u32).to_le_bytes());
    for t in tris {
        b.extend_from_slice(&[0u8; 12]);
        for v in t {
            for c in v {
                b.extend_from_slice(&c.to_le_bytes());
            }
        }
        b.extend_from_slice(&[0u8; 2]);
    }
    b
}

const SQUARE: [[[f32; 3]; 3]; 2] = [
    [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]],
    [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
];

#[test]
fn binary_stl_round_trip_welds_and_scales() {
    let m = read_stl_bytes(&binary_stl(&SQUARE), 1000.0).expect("valid STL");
    assert_eq!(m.triangles.len(), 2);
    assert_eq!(m.vertices.len(), 4);
    assert!((m.area() - 1e6).abs() < 1e-6);
}

#[test]
fn ascii_stl_is_parsed() {
    let text = "solid sq\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 1 1 0\n  endloop\n endfacet\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 1 0\n   vertex 0 1 0\n  endloop\n endfacet\nendsolid sq\n";
    let m = read_stl_bytes(text.as_bytes(), 1.0).expect("valid ASCII STL");
    assert_eq!(m.triangles.len(), 2);
    assert_eq!(m.vertices.len(), 4);
}

#[test]
fn bad_stl_is_an_error_not_a_panic() {
    assert!(matches!(read_stl_bytes(b"xx", 1.0), Err(StlError::TooShort { len: 2 })));
    let mut b = binary_stl(&SQUARE);
    b.truncate(b.len() - 10);
    assert!(matches!(
        read_stl_bytes(&b, 1.0),
        Err(StlError::SizeMismatch { count: 2, .. })
    ));
    let bad = "solid x\n outer loop\n vertex 0 0 zz\n endloop\nendsolid\n";
    let e = read_stl_bytes(bad.as_bytes(), 1.0).unwrap_err();
    assert!(e.to_string().contains("zz"), "{e}");
    let two = "solid x\n outer loop\n vertex 0 0 0\n vertex 1 0 0\n endloop\nendsolid\n";
    assert!(matches!(
        read_stl_bytes(two.as_bytes(), 1.0),
        Err(StlError::Ascii { .. })
    ));
    let empty = binary_stl(&[]);
    assert!(matches!(read_stl_bytes(&empty, 1.0), Err(StlError::Mesh(_))));
    let mut nan = SQUARE;
    nan[0][1][0] = f32::NAN;
    assert!(matches!(read_stl_bytes(&binary_stl(&nan), 1.0), Err(StlError::Mesh(_))));
    assert!(matches!(
        read_stl_bytes(&binary_stl(&SQUARE), -1.0),
        Err(StlError::BadScale(_))
    ));
    assert!(sim_backend::mesh::read_stl("/nonexistent/x.stl", 1.0).is_err());
}

/// A UV sphere of radius `r` centred at `c`, outward normals.
fn sphere(r: f64, c: Vector3<f64>, n: usize) -> TriMesh {
    let mut soup = Vec::new();
    let p = |i: usize, j: usize| {
        let th = std::f64::consts::PI * i as f64 / n as f64;
        let ph = std::f64::consts::TAU * j as f64 / (2 * n) as f64;
        c + Vector3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()) * r
    };
    for i in 0..n {
        for j in 0..2 * n {
            let (a, b, cc, d) = (p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1));
            soup.push([a, b, cc]);
            soup.push([a, cc, d]);
        }
    }
    let mut m = TriMesh::from_soup(&soup, 1e-9).expect("sphere");
    m.orient_at_extreme(&Vector3::z(), &(-Vector3::z()));
    m
}

#[test]
fn sdf_matches_the_analytic_sphere_distance() {
    let m = sphere(20.0, Vector3::zeros(), 60);
    let sdf = SignedDistanceField::from_mesh(&m, 0.5, 2.0).expect("sdf");
    let mut worst: f64 = 0.0;
    for k in 0..200 {
        let dir = Vector3::new(
            (k as f64 * 0.37).sin(),
            (k as f64 * 0.71).cos(),
            (k as f64 * 0.13).sin(),
        )
        .normalize();
        let d = -1.0 + 2.0 * (k as f64 / 200.0);
        let p = dir * (20.0 + d);
        let (phi, g) = sdf.sample(&p);
        worst = worst.max((phi - d).abs());
        assert!((g.normalize() - dir).norm() < 0.05, "normal at {p:?}");
    }
    // faceting of a 60-segment sphere (≈0.05 mm) plus interpolation
    assert!(worst < 0.08, "worst SDF error {worst} mm");
    assert_eq!(sdf.distance(&Vector3::new(100.0, 0.0, 0.0)), 2.0);
}

/// The per-block lower bound the active-set scans reject vertices with
/// never exceeds the field (else a vertex in contact could be skipped), and
/// is tight enough to reject points beyond the band.
#[test]
fn sdf_block_lower_bound_never_exceeds_the_field() {
    let m = sphere(20.0, Vector3::zeros(), 60);
    let sdf = SignedDistanceField::from_mesh(&m, 0.5, 2.0).expect("sdf");
    let (mut rejected, mut far) = (0, 0);
    for k in 0..5000 {
        let f = k as f64;
        let p = Vector3::new(
            23.0 * (f * 0.377).sin(),
            23.0 * (f * 0.711).cos(),
            23.0 * (f * 0.131).sin(),
        );
        let (lb, d) = (sdf.lower_bound(&p), sdf.distance(&p));
        assert!(lb <= d + 1e-6, "lower bound {lb} above the field {d} at {p:?}");
        if d >= 1.5 {
            far += 1;
            if lb >= 1.5 {
                rejected += 1;
            }
        }
    }
    assert!(far > 500, "enough far points: {far}");
    assert!(
        rejected * 2 > far,
        "the bound rejects most far points: {rejected} of {far}"
    );
    assert_eq!(sdf.lower_bound(&Vector3::new(100.0, 0.0, 0.0)), 2.0);
}

#[test]
fn parametric_implant_set_is_sane() {
    let d = ImplantDims::default();
    let f = FemurDims::default();
    let condyles = f.condyles_mesh(1.0);
    let trochlea = f.trochlea_mesh(1.0);
    let insert = d.insert.mesh(&f, 1.0);
    let button = d.patella.mesh(22.0, 1.0);
    for m in [&condyles, &trochlea, &insert, &button] {
        assert!(m.triangles.len() > 500);
        assert!((m.mean_edge() - 1.0).abs() < 0.5, "edge {}", m.mean_edge());
    }
    let bb = button.aabb();
    assert!((bb.extent().x - 2.0 * d.patella.base_radius()).abs() < 1.0);
    assert!((bb.min.y + 22.0).abs() < 0.05, "apex at −composite: {}", bb.min.y);
    // condyles: lowest vertex at the distal depth, normal pointing distally
    let cb = condyles.aabb();
    assert!((cb.min.z - f.distal_z()).abs() < 0.05);
    let ib = insert.aabb();
    assert!(
        (ib.min.z - f.distal_z()).abs() < 1e-9,
        "dwell points at the distal depth"
    );
}

/// Sphere (the button's dome) pressed into a plane: the elastic-foundation
/// force over the mesh vertices must match the analytic integral
/// F = ∫ p(d − r²/2R) 2πr dr for the same law.
#[test]
fn mesh_contact_matches_the_analytic_foundation_solution() {
    let law = Foundation {
        modulus: 2140.0,
        thickness: 7.0,
    };
    let r = 19.0;
    let dims = sim_backend::mesh::PatellaDims {
        r_dome: r,
        dome_height: 9.4,
        medialisation: 0.0,
    };
    // plane z = 0 (femur), normal +z; dome apex pointing −z, posed above it
    let plane = {
        let n = 80;
        let mut soup = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let x0 = -40.0 + i as f64;
                let y0 = -40.0 + j as f64;
                let a = Vector3::new(x0, y0, 0.0);
                let b = Vector3::new(x0 + 1.0, y0, 0.0);
                let c = Vector3::new(x0 + 1.0, y0 + 1.0, 0.0);
                let d = Vector3::new(x0, y0 + 1.0, 0.0);
                soup.push([a, b, c]);
                soup.push([a, c, d]);
            }
        }
        TriMesh::from_soup(&soup, 1e-9).expect("plane")
    };
    let sdf = SignedDistanceField::from_mesh(&plane, 0.5, 2.0).expect("sdf");
    let analytic = |depth: f64| {
        let n = 20000;
        let rmax = (2.0 * r * depth).sqrt();
        (0..n)
            .map(|k| {
                let rr = (k as f64 + 0.5) / n as f64 * rmax;
                let d = depth - rr * rr / (2.0 * r);
                law.pressure(d.max(0.0)).0 * std::f64::consts::TAU * rr * rmax / n as f64
            })
            .sum::<f64>()
    };
    for edge in [1.0, 0.5, 0.25] {
        let dome = dims.mesh(0.0, edge);
        let surf = ContactSurface::from_mesh(&dome, f64::NEG_INFINITY);
        // dome apex is at y = 0 pointing −y; rotate so it points −z
        let rot = Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
        let depth = 0.15;
        let t = Vector3::new(0.3, 0.2, -depth);
        let all: Vec<u32> = (0..surf.points.len() as u32).collect();
        let mut models = LocalModels::default();
        let mut scratch = Vec::new();
        models.update(&sdf, &surf, &all, &rot, &t, 0.15, &mut scratch);
        let ev = contact::evaluate_models(
            &models,
            &surf,
            &rot,
            &t,
            &law,
            &Friction { mu: 0.0, eps: 1.0 },
            None,
            false,
        );
        let exact = analytic(depth);
        let rel = (ev.force.z - exact).abs() / exact;
        println!(
            "edge {edge}: mesh {:.2} N, analytic {:.2} N, error {:.2} %",
            ev.force.z,
            exact,
            rel * 100.0
        );
        assert!(ev.force.x.abs() < 0.02 * exact && ev.force.y.abs() < 0.02 * exact);
        assert!(
            rel < if edge < 0.6 { 0.04 } else { 0.08 },
            "edge {edge}: rel error {rel}"
        );
    }
}

/// A 20 mm ball's distance field and a 19 mm dome (the button's shape),
/// for the local-model and evaluation tests.
fn ball_and_dome() -> (SignedDistanceField, sim_backend::mesh::PatellaDims) {
    let ball = sphere(20.0, Vector3::zeros(), 24);
    let sdf = SignedDistanceField::from_mesh(&ball, 0.5, 2.0).expect("sdf");
    let dims = sim_backend::mesh::PatellaDims {
        r_dome: 19.0,
        dome_height: 9.4,
        medialisation: 0.0,
    };
    (sdf, dims)
}

/// An update with the same active vertices in the same order (rebuilt in
/// place) gives the same models as the general path (the vertices
/// re-slotted through the scratch map): stale ones rebuilt at the new pose,
/// the others kept. Checked by breaking the in-place path (rebuilding none,
/// or every one): both fail here.
#[test]
fn local_models_updated_in_place_equal_the_general_update() {
    let (sdf, dims) = ball_and_dome();
    let surf = ContactSurface::from_mesh(&dims.mesh(0.0, 1.0), f64::NEG_INFINITY);
    let rot = Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
    // the dome's apex (its frame's origin) just above the ball's top
    let t0 = Vector3::new(0.0, 0.0, 20.1);
    let active: Vec<u32> = (0..surf.points.len() as u32)
        .filter(|&i| sdf.distance(&(rot * surf.points[i as usize] + t0)) < 1.5)
        .collect();
    assert!(active.len() > 20, "{} vertices near the ball", active.len());
    let mut scratch = Vec::new();
    let mut first = LocalModels::default();
    first.update(&sdf, &surf, &active, &rot, &t0, 0.25, &mut scratch);
    // a rotation about the apex: vertices far from the axis move beyond
    // the rebuild distance, those near it do not
    let turn = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.08) * rot;
    let t1 = t0;
    let mut in_place = first.clone();
    let rebuilt = in_place.update(&sdf, &surf, &active, &turn, &t1, 0.25, &mut scratch);
    assert!(
        rebuilt > 0 && rebuilt < active.len(),
        "{rebuilt} of {} rebuilt",
        active.len()
    );
    // the general path: one vertex fewer, so the sets differ
    let mut general = first.clone();
    let n = active.len() - 1;
    let rebuilt_general = general.update(&sdf, &surf, &active[..n], &turn, &t1, 0.25, &mut scratch);
    assert_eq!(&in_place.models[..n], &general.models[..]);
    let last_rebuilt = usize::from(in_place.models[n] != first.models[n]);
    assert_eq!(rebuilt, rebuilt_general + last_rebuilt);
    assert!(scratch.iter().all(|&s| s == u32::MAX), "scratch left clean");
}

/// An evaluation without the tangent gives the same forces, moments,
/// centres of pressure and energy, bit for bit, as one with it, friction
/// included (the friction tangent is built only for the tangent). Checked
/// by breaking it (the friction direction scaled by 1 + 1e-12 in the
/// evaluation without the tangent): fails here.
#[test]
fn an_evaluation_without_the_tangent_gives_the_same_loads() {
    let (sdf, dims) = ball_and_dome();
    let surf = ContactSurface::from_mesh(&dims.mesh(0.0, 1.0), 0.0);
    let rot = Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
    // the dome pressed 0.6 mm into the ball's top, sliding and turning
    // since the previous solve
    let t = Vector3::new(0.0, 0.0, 19.4);
    let active: Vec<u32> = (0..surf.points.len() as u32)
        .filter(|&i| sdf.distance(&(rot * surf.points[i as usize] + t)) < 0.3)
        .collect();
    let mut models = LocalModels::default();
    models.update(&sdf, &surf, &active, &rot, &t, 0.25, &mut Vec::new());
    let r_prev = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.002) * rot;
    let t_prev = t + Vector3::new(0.004, -0.003, 0.0);
    let prev = Some(contact::PrevPose {
        r: &r_prev,
        t: &t_prev,
        dt: 0.02,
    });
    let law = Foundation {
        modulus: 500.0,
        thickness: 8.0,
    };
    let fric = Friction { mu: 0.05, eps: 0.1 };
    let with = contact::evaluate_models(&models, &surf, &rot, &t, &law, &fric, prev, true);
    let without = contact::evaluate_models(&models, &surf, &rot, &t, &law, &fric, prev, false);
    assert!(with.in_contact > 20, "{} vertices in contact", with.in_contact);
    assert!(with.stiffness.norm() > 0.0 && without.stiffness == nalgebra::Matrix6::zeros());
    let loads = |e: &contact::ContactEval| {
        let mut v: Vec<u64> = Vec::new();
        for x in [
            e.force,
            e.moment,
            e.side_force[0],
            e.side_force[1],
            e.side_cop[0],
            e.side_cop[1],
        ] {
            v.extend(x.iter().map(|c| c.to_bits()));
        }
        v.extend([e.side_normal[0], e.side_normal[1], e.energy].map(f64::to_bits));
        v.push(e.in_contact as u64);
        v
    };
    assert_eq!(loads(&with), loads(&without));
    // friction is on: the force is not along the contact normal alone
    assert!(
        with.force.x.abs() + with.force.y.abs() > 1e-3 * with.force.z.abs(),
        "{:?}",
        with.force
    );
}
