//! The depth lane's RVL read by another implementation: rerun's decoder (`re_rvl`, what its
//! viewer runs on an `EncodedDepthImage`) gives back the camera's millimetres from deixis's
//! bytes, and deixis's decoder agrees with it on every frame.

use deixis_video::rvl;

/// A depth frame like a camera's: a floor sloping away, a box nearer, holes where nothing
/// reflected (runs of zeros at the edges and in patches), and noise of a few millimetres, from a
/// fixed linear congruential sequence.
fn camera_frame(width: u32, height: u32, seed: u64) -> Vec<u16> {
    let mut state = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
    let mut noise = move || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((state >> 33) % 9) as i32 - 4
    };
    let mut mm = Vec::with_capacity((width * height) as usize);
    for y in 0..height {
        for x in 0..width {
            let hole = x < 6 || (x / 16 + y / 16) % 11 == 3;
            let in_box = (width / 3..width / 2).contains(&x) && (height / 2..height).contains(&y);
            let base = if in_box { 900 } else { 2500 - 3 * y as i32 };
            mm.push(if hole {
                0
            } else {
                (base + noise()).clamp(1, 65535) as u16
            });
        }
    }
    mm
}

fn reruns(bytes: &[u8]) -> Vec<u16> {
    let meta = re_rvl::RosRvlMetadata::parse(bytes).expect("rerun parses the header");
    assert!(!meta.has_quantization());
    re_rvl::decode_rvl_with_quantization(bytes, &meta)
        .expect("rerun decodes the stream")
        .into_iter()
        .map(|v| {
            assert!(v.fract() == 0.0 && (0.0..=65535.0).contains(&v), "{v}");
            v as u16
        })
        .collect()
}

#[test]
fn reruns_decoder_reads_the_camera_millimetres_back() {
    for (width, height, seed) in [(640, 480, 1), (320, 240, 2), (1280, 720, 3), (17, 3, 4)] {
        let mm = camera_frame(width, height, seed);
        let bytes = rvl::encode(width, height, &mm).unwrap();
        assert_eq!(reruns(&bytes), mm, "{width} x {height}");
        let ours = rvl::decode(&bytes).unwrap();
        assert_eq!((ours.width, ours.height), (width, height));
        assert_eq!(ours.mm, mm);
        // Lossless and smaller: a noisy camera frame in under half its raw bytes (the tiny
        // frame is mostly its 20-byte header).
        if width >= 320 {
            assert!(bytes.len() < mm.len(), "{} bytes", bytes.len());
        }
    }
}

#[test]
fn the_extremes_decode_alike_in_both_decoders() {
    let mm: Vec<u16> = (0..4096_u32)
        .map(|i| match i % 7 {
            0 | 1 => 0,
            2 => 65535,
            3 => 1,
            _ => (i * 7919 % 65535) as u16 + 1,
        })
        .collect();
    let bytes = rvl::encode(64, 64, &mm).unwrap();
    assert_eq!(reruns(&bytes), mm);
    assert_eq!(rvl::decode(&bytes).unwrap().mm, mm);
}

#[test]
fn a_stream_cut_short_is_refused_by_both() {
    let mm = camera_frame(64, 48, 9);
    let bytes = rvl::encode(64, 48, &mm).unwrap();
    let cut = &bytes[..bytes.len() - 8];
    assert!(rvl::decode(cut).is_err());
    let meta = re_rvl::RosRvlMetadata::parse(cut).unwrap();
    assert!(re_rvl::decode_rvl_with_quantization(cut, &meta).is_err());
}
