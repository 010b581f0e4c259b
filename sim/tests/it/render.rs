use hvs_control::camera::Intrinsics;
use hvs_control::vision::{DetectorConfig, MarkerModel, detect};
use hvs_sim::render::{Renderer, SceneGeometry};
use hvs_sim::{Scenario, SimWorld};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// A camera at `eye` looking at `target` (world), upright (image y towards world −z), rolled.
fn look_at(eye: Vector3<f64>, target: Vector3<f64>, roll: f64) -> Isometry3<f64> {
    let z = (target - eye).normalize();
    let x = (-Vector3::z()).cross(&z).normalize();
    let y = z.cross(&x);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]))
        * Rotation3::from_axis_angle(&Vector3::z_axis(), roll);
    Isometry3::from_parts(
        Translation3::from(eye),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// Square centres found by the detector in rendered frames are the analytic pinhole
/// projections, over many poses, fx ≠ fy, off-centre principal points and odd image sizes.
#[test]
fn rendered_marker_matches_the_pinhole_model() {
    let scenario = Scenario::default();
    let world = SimWorld::new(&scenario).unwrap();
    let geometry = SceneGeometry::new(&world);
    let marker = MarkerModel::default();
    let world_from_marker = scenario.world_from_marker();
    let cameras = [
        Intrinsics::new(700.0, 700.0, 640.0, 360.0, 1280, 720).unwrap(),
        Intrinsics::new(650.0, 690.0, 300.7, 250.2, 641, 479).unwrap(),
        Intrinsics::new(520.0, 510.0, 410.3, 290.9, 803, 601).unwrap(),
    ];
    let mut scratch = Vec::new();
    let mut worst = 0.0f64;
    let mut count = 0;
    for k in cameras {
        let mut renderer = Renderer::new(k.width, k.height).unwrap();
        for (i, (dist, bearing, height, roll)) in [
            (0.40f64, 0.0f64, 0.80, 0.0),
            (0.55, 0.15, 0.86, 0.05),
            (0.8, -0.3, 0.95, -0.1),
            (1.2, 0.5, 1.0, 0.2),
            (1.8, -0.6, 1.1, 0.0),
            (2.6, 0.35, 1.6, -0.15),
        ]
        .into_iter()
        .enumerate()
        {
            // Cameras in front of the board (world −y), looking at a point near its centre.
            let eye = Vector3::new(dist * bearing.sin(), -dist * bearing.cos(), height);
            let target =
                world_from_marker.translation.vector + Vector3::new(0.02 * i as f64, 0.0, -0.01);
            let camera = look_at(eye, target, roll);
            let img = world
                .render_view(&geometry, &mut renderer, &camera, &k, &mut scratch)
                .unwrap();
            let grey = image::DynamicImage::ImageRgb8(img).to_luma8();
            let found = detect(&grey, &marker, &DetectorConfig::default()).unwrap_or_else(|e| {
                panic!("{}x{} view {i}: marker not found: {e}", k.width, k.height)
            });
            let camera_from_marker = camera.inverse() * world_from_marker;
            for (s, p) in found.points.iter().enumerate() {
                let c = marker.centres[s];
                let truth = k.project(&(camera_from_marker * Point3::new(c.x, c.y, 0.0)));
                let err = (p - truth).norm();
                worst = worst.max(err);
                count += 1;
                assert!(
                    err < 0.25,
                    "{}x{} view {i} square {s}: {err:.3} px from the pinhole projection",
                    k.width,
                    k.height
                );
            }
        }
    }
    eprintln!("rendered square centres: worst {worst:.4} px over {count} points");
}

/// The same state renders to the same bytes.
#[test]
fn rendering_is_deterministic() {
    let world = SimWorld::new(&Scenario::default()).unwrap();
    let geometry = SceneGeometry::new(&world);
    let mut renderer = Renderer::new(640, 360).unwrap();
    let k = Intrinsics::new(350.0, 350.0, 320.0, 180.0, 640, 360).unwrap();
    let camera = look_at(
        Vector3::new(0.3, -1.5, 1.0),
        Vector3::new(0.0, 0.0, 0.8),
        0.0,
    );
    let mut scratch = Vec::new();
    let a = world
        .render_view(&geometry, &mut renderer, &camera, &k, &mut scratch)
        .unwrap();
    let b = world
        .render_view(&geometry, &mut renderer, &camera, &k, &mut scratch)
        .unwrap();
    assert!(a.as_raw() == b.as_raw(), "two renders of one state differ");
    // A size mismatch is an error, not a panic.
    let wrong = Intrinsics::new(350.0, 350.0, 320.0, 180.0, 641, 360).unwrap();
    assert!(
        world
            .render_view(&geometry, &mut renderer, &camera, &wrong, &mut scratch)
            .is_err()
    );
}

/// Every shader in shaders/ parses and validates with naga, without a GPU.
#[test]
fn shaders_validate_with_naga() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../shaders");
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "wgsl") {
            let text = std::fs::read_to_string(&path).unwrap();
            let module = naga::front::wgsl::parse_str(&text)
                .unwrap_or_else(|e| panic!("{}: {}", path.display(), e.emit_to_string(&text)));
            naga::valid::Validator::new(
                naga::valid::ValidationFlags::all(),
                naga::valid::Capabilities::default(),
            )
            .validate(&module)
            .unwrap_or_else(|e| panic!("{}: {e:?}", path.display()));
            n += 1;
        }
    }
    assert!(n >= 1, "no shaders found in {dir}");
}

fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The colour and grey frames of the paper's start view and of the grasp view, as hashes of
/// their bytes, so that a change of the renderer that changes a pixel is seen.
///
/// History: splitting the renderer into two pipelines (the marker's coverage had been behind a
/// branch every fragment paid for, 21-26 ms a frame on llvmpipe), drawing the squares only inside
/// their scissored boxes and reading back grey separately changed no byte of the colour frames
/// (their hashes were then 0x265821cad80f4eae and 0xc279c8071990b38a, the old renderer's). The
/// winding fix of `back_faces_are_culled` then changed them to the constants below. llvmpipe
/// only (another adapter rasterizes and rounds its own way).
#[test]
fn rendered_frames_are_unchanged() {
    use hvs_sim::render::Readback;
    let start = Scenario {
        name: "start".into(),
        ..Scenario::default()
    };
    let mut goal = Scenario {
        name: "grasp".into(),
        ..Scenario::default()
    };
    goal.robot.base = goal.goal.base;
    goal.robot.joints = goal.goal.joints;
    let mut scratch = Vec::new();
    for (scenario, colour_hash, grey_hash) in [
        (&start, 0x7022_d313_1789_05c2_u64, 0x8c89_0b5f_b83e_5ee4_u64),
        (&goal, 0xecbf_d0e9_2361_71f8, 0x4e61_b42f_493a_dcec),
    ] {
        let world = SimWorld::new(scenario).unwrap();
        let geometry = SceneGeometry::new(&world);
        let camera = world.true_world_from_camera().unwrap();
        let k = scenario.intrinsics();
        // A fresh renderer, grey first: a pass with only the grey target once left it uncleared
        // (the sky black) until a colour frame had been drawn.
        let mut renderer = Renderer::new(1280, 720).unwrap();
        let llvmpipe = renderer.adapter().contains("llvmpipe");
        let grey_only = world
            .render_view_frame(
                &geometry,
                &mut renderer,
                &camera,
                &k,
                &mut scratch,
                Readback::Grey,
            )
            .unwrap();
        let frame = world
            .render_view_frame(
                &geometry,
                &mut renderer,
                &camera,
                &k,
                &mut scratch,
                Readback::GreyAndColour,
            )
            .unwrap();
        let rgb = frame.colour.unwrap();
        assert!(grey_only.colour.is_none());
        assert!(
            grey_only.grey == frame.grey,
            "{}: the grey frame depends on whether colour is read back",
            scenario.name
        );
        // The grey image is the luma of the colour one (before quantization: within a level).
        let worst = rgb
            .pixels()
            .zip(frame.grey.pixels())
            .map(|(c, g)| {
                let [r, gr, b] = c.0.map(f64::from);
                (0.2126 * r + 0.7152 * gr + 0.0722 * b - f64::from(g.0[0])).abs()
            })
            .fold(0.0, f64::max);
        assert!(
            worst <= 1.5,
            "{}: grey is {worst} levels off the colour's luma",
            scenario.name
        );
        let (c, g) = (fnv1a(rgb.as_raw()), fnv1a(frame.grey.as_raw()));
        eprintln!("{}: colour {c:#018x}, grey {g:#018x}", scenario.name);
        if llvmpipe {
            assert_eq!(c, colour_hash, "{}: colour frame changed", scenario.name);
            assert_eq!(g, grey_hash, "{}: grey frame changed", scenario.name);
        }
    }
}

/// Faces are culled by the side they face: from inside the table nothing of it is drawn, from
/// in front of it the table fills the middle of the view.
///
/// Regression: the front-face winding was inverted, so every solid was drawn by its inner faces
/// (the far walls of the ground box showed as steps at the horizon); with flat, two-sided
/// shading no other test could tell.
#[test]
fn back_faces_are_culled() {
    let scenario = Scenario::default();
    let world = SimWorld::new(&scenario).unwrap();
    let geometry = SceneGeometry::new(&world);
    let k = Intrinsics::new(300.0, 300.0, 160.0, 120.0, 320, 240).unwrap();
    let mut renderer = Renderer::new(k.width, k.height).unwrap();
    let mut scratch = Vec::new();
    let [tx, ty] = scenario.table.centre;
    let centre = Vector3::new(tx, ty, scenario.table.size[2] / 2.0);
    let blue = |img: &image::RgbImage| {
        let px = img.get_pixel(k.width / 2, k.height / 2).0.map(i32::from);
        px[2] > px[0] + 40
    };
    let inside = look_at(centre, centre + Vector3::new(0.0, 1.0, 0.0), 0.0);
    let img = world
        .render_view(&geometry, &mut renderer, &inside, &k, &mut scratch)
        .unwrap();
    assert!(
        !blue(&img),
        "from inside, the table's inner faces were drawn"
    );
    let front = look_at(centre - Vector3::new(0.0, 1.5, 0.0), centre, 0.0);
    let img = world
        .render_view(&geometry, &mut renderer, &front, &k, &mut scratch)
        .unwrap();
    assert!(blue(&img), "from in front, the table was not drawn");
}

/// An image larger than the adapter can draw is an error naming the limit, and, through a
/// scenario, the scenario's `[camera] size`.
#[test]
fn too_large_images_name_the_adapter_limit_and_the_setting() {
    let e = Renderer::new(100_000, 16).unwrap_err().to_string();
    assert!(
        e.contains("max_texture_dimension_2d") && e.contains("100000x16"),
        "{e}"
    );
    let mut scenario = Scenario::from_toml("[camera]\nsize = [1280, 720]\n", "mine.toml").unwrap();
    scenario.camera.size = [100_000, 16];
    let e = scenario.renderer().unwrap_err().to_string();
    assert!(
        e.contains("mine.toml") && e.contains("line 2") && e.contains("camera.size"),
        "{e}"
    );
}

/// The per-body meshes a viewer poses itself (`hvs run --rrd`), each placed at its body's
/// `body_pose`, are exactly the triangles the renderer draws, and every body is named once.
#[test]
fn body_meshes_posed_by_their_bodies_are_the_drawn_triangles() {
    let world = SimWorld::new(&Scenario::default()).unwrap();
    let geometry = SceneGeometry::new(&world);
    let mut drawn = Vec::new();
    geometry.vertices(&world, &mut drawn);
    let meshes = geometry.body_meshes(&world);
    let mut names: Vec<&str> = meshes.iter().map(|m| m.name.as_str()).collect();
    names.sort_unstable();
    let count = names.len();
    names.dedup();
    assert_eq!(names.len(), count, "a body named twice: {names:?}");
    for (name, robot, fixed) in [
        ("ground", false, true),
        ("table", false, true),
        ("board", false, true),
        ("bottle", false, false),
        ("chassis_link", true, false),
        ("wrist_3_link", true, false),
    ] {
        let m = meshes.iter().find(|m| m.name == name);
        let m = m.unwrap_or_else(|| panic!("{name} missing from {names:?}"));
        assert_eq!((m.robot, m.fixed), (robot, fixed), "{name}");
    }
    // Posed, quantized to 10 um and sorted, both vertex sets agree within one step.
    let key = |p: Vector3<f64>| (p * 1e5).map(|x| x.round() as i64);
    let mut posed = Vec::new();
    for m in &meshes {
        assert_eq!(m.positions.len(), m.normals.len(), "{}", m.name);
        let world_from_body = world.body_pose(&m.name).unwrap();
        for p in &m.positions {
            let p = Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            posed.push(key((world_from_body * p).coords));
        }
    }
    let mut drawn: Vec<_> = drawn
        .iter()
        .map(|v| key(Vector3::new(v.position[0], v.position[1], v.position[2]).cast()))
        .collect();
    assert_eq!(posed.len(), drawn.len());
    posed.sort_by_key(|p| (p.x, p.y, p.z));
    drawn.sort_by_key(|p| (p.x, p.y, p.z));
    for (i, (a, b)) in posed.iter().zip(&drawn).enumerate() {
        assert!(
            (a - b).abs().max() <= 1,
            "vertex {i}: {a:?} vs {b:?} (10 um)"
        );
    }
}
