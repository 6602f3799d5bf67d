//! `hpps-fuzz TARGET|all [--iters N] [--seed S] [--hang-ms MS]`: a fuzzing campaign per target
//! over its corpus in `fuzz/corpus/TARGET/`; crashing and hanging inputs are written to
//! `fuzz/artifacts/`. `hpps-fuzz seeds` (re)writes the seed corpora from the project's own
//! files and generators. Run from the repository root.
use hpps_fuzz::{campaign, corpus, small_pgm, target, MAP_YAML, TARGETS};

/// Wall time after which an execution is taken as hung for good (its CPU time is judged
/// against --hang-ms afterwards; on a loaded machine wall time says little).
const WATCHDOG_S: u64 = 60;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

fn arg<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> T {
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let which = args.first().cloned().unwrap_or_default();
    if which == "seeds" {
        write_seeds(Path::new("fuzz/corpus"));
        return;
    }
    let names: Vec<&str> = if which == "all" {
        TARGETS.iter().map(|t| t.name).collect()
    } else if target(&which).is_some() {
        vec![TARGETS.iter().find(|t| t.name == which).map(|t| t.name).unwrap_or_default()]
    } else {
        eprintln!(
            "usage: hpps-fuzz TARGET|all|seeds [--iters N] [--seed S] [--hang-ms MS]; targets: {}",
            TARGETS.iter().map(|t| t.name).collect::<Vec<_>>().join(", ")
        );
        std::process::exit(2);
    };
    let iters: u64 = arg(&args, "--iters", 1_000_000);
    let seed: u64 = arg(&args, "--seed", 1);
    let hang_ms: u64 = arg(&args, "--hang-ms", 1000);
    std::panic::set_hook(Box::new(|_| {}));
    let artifacts = PathBuf::from("fuzz/artifacts");
    let mut failed = false;
    for name in names {
        let t = target(name).expect("listed");
        let scratch = hpps_fuzz::scratch_dir(name);
        let seeds: Vec<Vec<u8>> = corpus(&Path::new("fuzz/corpus").join(name)).into_iter().map(|(_, b)| b).collect();
        // Watchdog: an execution running longer than --hang-ms is saved and ends the process.
        let started = Arc::new(AtomicU64::new(0));
        let current = Arc::new(Mutex::new(Vec::<u8>::new()));
        let epoch = Instant::now();
        let done = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let dog = {
            let (started, current, done, artifacts) =
                (started.clone(), current.clone(), done.clone(), artifacts.clone());
            std::thread::spawn(move || {
                while !done.load(Ordering::Relaxed) {
                    std::thread::sleep(std::time::Duration::from_millis(50));
                    let s = started.load(Ordering::Relaxed);
                    let now = epoch.elapsed().as_micros() as u64;
                    if s > 0 && now > s && (now - s) / 1_000_000 > WATCHDOG_S {
                        let _ = std::fs::create_dir_all(&artifacts);
                        let p = artifacts.join(format!("{name}-hang.bin"));
                        let _ = std::fs::write(&p, &*current.lock().unwrap_or_else(|e| e.into_inner()));
                        eprintln!("{name}: HANG (no result after {WATCHDOG_S} s); input saved to {}", p.display());
                        std::process::exit(3);
                    }
                }
            })
        };
        let t0 = Instant::now();
        let mut on_exec = |data: &[u8]| {
            let mut c = current.lock().unwrap_or_else(|e| e.into_inner());
            c.clear();
            c.extend_from_slice(data);
            started.store(epoch.elapsed().as_micros().max(1) as u64, Ordering::Relaxed);
        };
        let report = campaign(t, &seeds, iters, seed, &scratch, true, &mut on_exec);
        done.store(true, Ordering::Relaxed);
        let _ = dog.join();
        let secs = t0.elapsed().as_secs_f64();
        println!(
            "{name}: {} execs in {secs:.0} s ({:.0}/s), {} seeds, {} distinct outcomes, pool {}, {} crashes, slowest {:.1} ms CPU",
            report.execs,
            report.execs as f64 / secs.max(1e-9),
            seeds.len(),
            report.outcomes,
            report.pool,
            report.crashes.len(),
            report.slowest_ms
        );
        if !report.crashes.is_empty() {
            failed = true;
            std::fs::create_dir_all(&artifacts).expect("artifacts folder");
            for (k, (msg, data)) in report.crashes.iter().take(20).enumerate() {
                let p = artifacts.join(format!("{name}-crash-{k}.bin"));
                std::fs::write(&p, data).expect("write artifact");
                println!("  crash {k}: {msg} ({})", p.display());
            }
        }
        if report.slowest_ms > hang_ms as f64 {
            failed = true;
            std::fs::create_dir_all(&artifacts).expect("artifacts folder");
            let p = artifacts.join(format!("{name}-slow.bin"));
            std::fs::write(&p, &report.slowest).expect("write artifact");
            println!("  slower than {hang_ms} ms CPU: {}", p.display());
        }
        let _ = std::fs::remove_dir_all(&scratch);
    }
    if failed {
        std::process::exit(1);
    }
}

/// Small, valid inputs for every target, from the project's own files and generators.
fn write_seeds(root: &Path) {
    let put = |t: &str, name: &str, bytes: &[u8]| {
        let d = root.join(t);
        std::fs::create_dir_all(&d).expect("corpus folder");
        std::fs::write(d.join(name), bytes).expect("write seed");
    };
    let read = |p: &str| std::fs::read(p).unwrap_or_else(|e| panic!("{p}: {e} (run from the repository root)"));
    // Safetensors: a tiny YOLOv5 and a tiny HRNet+MEBOW, and small files of every dtype.
    let tmp = std::env::temp_dir().join(format!("hpps-fuzz-seeds-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).expect("tmp");
    let save = |target: &str, name: &str, t: &[(String, hpps_runtime::HostTensor)]| {
        let p = tmp.join(name);
        hpps_runtime::weights::save(&p, t, None, true).expect("save seed");
        put(target, name, &std::fs::read(&p).expect("read seed"));
    };
    save("models", "yolov5_tiny.safetensors", &hpps_models::yolov5::random_weights::state_dict(0.33, 0.01, 2, 1));
    let spec = hpps_models::hrnet::random_weights::Spec {
        stem: 8,
        layer1_planes: 4,
        layer1_blocks: 1,
        stages: vec![hpps_models::hrnet::random_weights::StageSpec {
            modules: 1,
            block: hpps_models::hrnet::random_weights::BlockKind::Basic,
            blocks: vec![1, 1],
            channels: vec![4, 8],
        }],
        joints: 6,
        hoe: Some((vec![8, 8, 8], 8)),
    };
    save("models", "hrnet_tiny_mebow.safetensors", &spec.state_dict(1));
    let t = |shape: Vec<usize>| hpps_runtime::HostTensor::new(shape.clone(), vec![0.5; shape.iter().product()]);
    save(
        "safetensors",
        "two_tensors.safetensors",
        &[("a".into(), t(vec![2, 3])), ("images".into(), t(vec![1, 3, 2, 2]))],
    );
    for (dtype, size) in [("F16", 2), ("BF16", 2), ("F64", 8), ("I32", 4)] {
        let header = format!(
            "{{\"__metadata__\":{{\"kind\":\"seed\"}},\"x\":{{\"dtype\":\"{dtype}\",\"shape\":[2,2],\"data_offsets\":[0,{}]}}}}",
            4 * size
        );
        let mut b = (header.len() as u64).to_le_bytes().to_vec();
        b.extend_from_slice(header.as_bytes());
        b.extend(std::iter::repeat_n(0x3c, 4 * size));
        put("safetensors", &format!("dtype_{}.safetensors", dtype.to_lowercase()), &b);
    }
    let _ = std::fs::remove_dir_all(&tmp);
    // Images: one of each format the tools read.
    let img = image::RgbaImage::from_fn(9, 7, |x, y| image::Rgba([(x * 20) as u8, (y * 30) as u8, 90, 255]));
    for (name, fmt) in [
        ("small.png", image::ImageFormat::Png),
        ("small.bmp", image::ImageFormat::Bmp),
        ("small.gif", image::ImageFormat::Gif),
    ] {
        let mut c = std::io::Cursor::new(vec![]);
        img.write_to(&mut c, fmt).expect("encode seed");
        put("image", name, &c.into_inner());
    }
    let mut c = std::io::Cursor::new(vec![]);
    image::DynamicImage::ImageRgba8(img).to_rgb8().write_to(&mut c, image::ImageFormat::Jpeg).expect("jpeg");
    put("image", "small.jpg", &c.into_inner());
    // TOML, JSON, YAML and PGM.
    put("camera", "camera.toml", &read("configs/camera.toml"));
    put("camera", "example.toml", hpps::CameraSetup::example().to_toml_string().as_bytes());
    let mut c = b"[camera]\nros_camera_info = \"calib.yaml\"\nuse = \"projection_matrix\"\n\n[mount]\nheight = 0.55\npitch = 0.1\n\0".to_vec();
    c.extend(read("configs/camera_info.yaml"));
    put("camera", "ros_camera_info.bin", &c);
    put(
        "camera",
        "ros_camera_info_block.bin",
        b"[camera]\nros_camera_info = \"calib.yaml\"\n\n[mount]\nheight = 0.55\n\0\
          image_width: 640\nimage_height: 480\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data:\n  - 607.3\n  - 0\n  \
          - 320.6\n  - 0\n  - 607.6\n  - 241.2\n  - 0\n  - 0\n  - 1\ndistortion_model: plumb_bob\n\
          distortion_coefficients: {rows: 1, cols: 5,\n  data: [0, 0, 0, 0, 0]}\n",
    );
    put("trolley", "trolley.toml", &read("configs/trolley.toml"));
    put("trolley", "default.toml", hpps::TrolleyModel::default().to_toml_string().as_bytes());
    for s in ["static-hall", "crossing-crowd", "crowd-trolley"] {
        let text = String::from_utf8(read(&format!("scenarios/{s}.toml"))).expect("utf-8");
        let text: String = text
            .lines()
            .map(|l| if l.starts_with("map =") { "map = \"map.yaml\"".to_string() } else { l.to_string() })
            .collect::<Vec<_>>()
            .join("\n");
        put("scenario", &format!("{s}.toml"), text.as_bytes());
    }
    put("keypoints", "kp_example.json", &read("configs/kp_example.json"));
    put("keypoints", "kp_example_bins.json", &read("configs/kp_example_bins.json"));
    put(
        "odometry",
        "per_frame.bin",
        b"{\"x\": 0.0, \"y\": 0.0, \"theta\": 0.0}\n{\"x\": 0.25, \"y\": -0.01, \"theta\": 0.02}\n",
    );
    put(
        "odometry",
        "stamped.bin",
        b"{\"stamp\": 0.0, \"x\": 0.0, \"y\": 0.0, \"theta\": 0.0}\n{\"stamp\": 0.5, \"x\": 0.25, \"y\": -0.01, \"theta\": 0.02}\n\0\
          {\"frame\": \"000000.png\", \"stamp\": 0.1}\n{\"frame\": \"000001.png\", \"stamp\": 0.4}\n",
    );
    let mut m = MAP_YAML.as_bytes().to_vec();
    m.push(0);
    m.extend(small_pgm());
    put("map", "hall_small.bin", &m);
    let mut m = MAP_YAML.as_bytes().to_vec();
    m.push(0);
    m.extend(b"P2\n4 3\n255\n0 0 0 0\n0 254 254 0\n0 0 0 0\n");
    put("map", "ascii_pgm.bin", &m);
    put(
        "map",
        "block_origin_raw.bin",
        b"image: map.pgm\nresolution: 0.5\norigin:\n- 0.0\n- 0.0\n- 0.0\nmode: raw\nnegate: 0\n\0\
          P2\n4 3\n100\n0 0 0 0\n100 50 255 0\n0 0 0 0\n",
    );
    println!("seed corpora written under {}", root.display());
}
