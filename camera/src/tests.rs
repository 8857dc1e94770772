use super::sim::{FINGERS, Layout, draw_scene, encode_jpeg, finger_segments};
use super::v4l2::{
    BUF_FLAG_ERROR, BUF_FLAG_TIMESTAMP_MONOTONIC, BUF_FLAG_TSTAMP_SRC_SOE, BufferMeta, ClockPair, Converted,
    V4l2Camera, V4l2Config, frame_from_buffer, stamp_meaning,
};
use super::*;

/// A JPEG of `w` x `h`, as a camera would send it (SOI first).
fn jpeg(w: u32, h: u32) -> Vec<u8> {
    let mut rgb = vec![0; (w * h * 3) as usize];
    draw_scene(&mut rgb, w, h, &[], 0);
    encode_jpeg(&rgb, w, h, 80).unwrap()
}

fn decode(data: &[u8]) -> (usize, usize, Vec<u8>) {
    let mut d = zune_jpeg::JpegDecoder::new(zune_jpeg::zune_core::bytestream::ZCursor::new(data));
    let pixels = d.decode().unwrap();
    let info = d.info().unwrap();
    (info.width as usize, info.height as usize, pixels)
}

const CLOCKS: ClockPair = ClockPair { monotonic_ns: 5_000_000_000, unix_ns: 1_800_000_000_000_000_000 };

#[test]
fn a_monotonic_driver_stamp_becomes_the_capture_time_on_the_unix_clock() {
    let data = jpeg(64, 48);
    // The driver stamped the frame 33.5 ms before the dequeue (4.9665 s on CLOCK_MONOTONIC).
    let meta = BufferMeta {
        bytesused: data.len() as u32,
        flags: BUF_FLAG_TIMESTAMP_MONOTONIC | BUF_FLAG_TSTAMP_SRC_SOE,
        timestamp_s: 4,
        timestamp_us: 966_500,
        sequence: 41,
    };
    let Converted::Frame { frame, stamped_on_receive } = frame_from_buffer(meta, &data, 64, 48, CLOCKS) else {
        panic!("a good buffer is a frame");
    };
    assert!(!stamped_on_receive);
    assert_eq!(frame.capture_ns, CLOCKS.unix_ns - 33_500_000);
    assert_eq!(frame.received_ns, CLOCKS.unix_ns);
    assert_eq!((frame.device_sequence, frame.width, frame.height, frame.format), (41, 64, 48, "jpeg"));
    assert_eq!(frame.data, data);
}

#[test]
fn only_the_used_bytes_are_the_image_and_padding_after_it_is_kept_out() {
    let image = jpeg(32, 32);
    let mut mapped = image.clone();
    mapped.extend_from_slice(&[0u8; 4096]);
    let meta = BufferMeta {
        bytesused: image.len() as u32,
        flags: BUF_FLAG_TIMESTAMP_MONOTONIC,
        timestamp_s: 5,
        timestamp_us: 0,
        sequence: 0,
    };
    let Converted::Frame { frame, .. } = frame_from_buffer(meta, &mapped, 32, 32, CLOCKS) else { panic!() };
    assert_eq!(frame.data, image);
    assert_eq!(frame.capture_ns, CLOCKS.unix_ns, "stamped at the dequeue's instant");
    // bytesused beyond the mapping (a confused driver) is cut to the mapping.
    let long = BufferMeta { bytesused: u32::MAX, ..meta };
    let Converted::Frame { frame, .. } = frame_from_buffer(long, &mapped, 32, 32, CLOCKS) else { panic!() };
    assert_eq!(frame.data.len(), mapped.len());
}

#[test]
fn corrupted_and_non_jpeg_buffers_are_no_frames() {
    let data = jpeg(16, 16);
    let meta = BufferMeta {
        bytesused: data.len() as u32,
        flags: BUF_FLAG_TIMESTAMP_MONOTONIC | BUF_FLAG_ERROR,
        timestamp_s: 1,
        timestamp_us: 0,
        sequence: 3,
    };
    assert!(matches!(frame_from_buffer(meta, &data, 16, 16, CLOCKS), Converted::Corrupted(_)));
    let ok_flags = BufferMeta { flags: BUF_FLAG_TIMESTAMP_MONOTONIC, ..meta };
    assert!(matches!(frame_from_buffer(ok_flags, &[0u8; 100], 16, 16, CLOCKS), Converted::Corrupted(_)));
    let empty = BufferMeta { bytesused: 0, ..ok_flags };
    assert!(matches!(frame_from_buffer(empty, &data, 16, 16, CLOCKS), Converted::Corrupted(_)));
}

#[test]
fn a_stamp_of_another_clock_falls_back_to_the_receive_time_and_says_so() {
    let data = jpeg(16, 16);
    const COPY: u32 = 0x4000;
    let meta = BufferMeta { bytesused: data.len() as u32, flags: COPY, timestamp_s: 123, timestamp_us: 4, sequence: 9 };
    let Converted::Frame { frame, stamped_on_receive } = frame_from_buffer(meta, &data, 16, 16, CLOCKS) else {
        panic!()
    };
    assert!(stamped_on_receive);
    assert_eq!(frame.capture_ns, CLOCKS.unix_ns);
    assert!(stamp_meaning(COPY).contains("receive time"));
    assert!(stamp_meaning(BUF_FLAG_TIMESTAMP_MONOTONIC | BUF_FLAG_TSTAMP_SRC_SOE).contains("start of the frame"));
    assert!(stamp_meaning(BUF_FLAG_TIMESTAMP_MONOTONIC).contains("end of the frame"));
    // A stamp later than the dequeue's reading (impossible, but the clocks are two readings) is the dequeue's.
    let future =
        BufferMeta { flags: BUF_FLAG_TIMESTAMP_MONOTONIC, timestamp_s: 9, timestamp_us: 0, sequence: 1, ..meta };
    let Converted::Frame { frame, .. } = frame_from_buffer(future, &data, 16, 16, CLOCKS) else { panic!() };
    assert_eq!(frame.capture_ns, CLOCKS.unix_ns);
}

#[test]
fn device_counter_gaps_are_dropped_frames_and_a_restart_is_not() {
    let mut g = DeviceGaps::default();
    assert_eq!([0, 1, 2, 5, 6, 10].map(|s| g.observe(s)), [0, 0, 0, 2, 0, 3]);
    assert_eq!(g.dropped, 5);
    assert_eq!(g.observe(0), 0, "the device restarted its stream");
    assert_eq!((g.dropped, g.restarts), (5, 1));
    assert_eq!(g.observe(2), 1);
}

#[test]
fn the_ioctl_numbers_are_the_kernels() {
    // From linux/videodev2.h on a 64-bit machine (the numbers encode the structures' sizes).
    use super::v4l2::sys::request_codes as rc;
    assert_eq!(rc::QUERYCAP, 0x8068_5600);
    assert_eq!(rc::S_FMT, 0xc0d0_5605);
    assert_eq!(rc::REQBUFS, 0xc014_5608);
    assert_eq!(rc::QUERYBUF, 0xc058_5609);
    assert_eq!(rc::DQBUF, 0xc058_5611);
    assert_eq!(rc::STREAMON, 0x4004_5612);
    assert_eq!(rc::S_PARM, 0xc0cc_5616);
}

#[test]
fn a_missing_device_or_a_file_that_is_no_camera_is_a_clear_error() {
    let missing = V4l2Camera::open(&V4l2Config::new(std::path::Path::new("/dev/video-not-here"))).err().unwrap();
    assert!(missing.to_string().contains("/dev/video-not-here: cannot open it"), "{missing}");
    // A real ioctl on a real file: the kernel refuses VIDIOC_QUERYCAP on /dev/null (ENOTTY).
    let not_v4l2 = V4l2Camera::open(&V4l2Config::new(std::path::Path::new("/dev/null"))).err().unwrap();
    assert!(not_v4l2.to_string().contains("not a V4L2 device"), "{not_v4l2}");
}

#[test]
fn the_sim_camera_draws_the_object_and_the_fingers_close_toward_it() {
    let (w, h) = (160u32, 120u32);
    let layout = Layout::new(w, h);
    let tip_distance = |joints: &[f32]| -> f32 {
        let (ox, oy, _) = layout.object;
        let fingers = finger_segments(&layout, joints);
        assert_eq!(fingers.len(), FINGERS);
        fingers
            .iter()
            .map(|f| f.last().unwrap())
            .map(|&(_, _, x, y)| ((x - ox).powi(2) + (y - oy).powi(2)).sqrt())
            .sum()
    };
    let open = tip_distance(&[0.0; 8]);
    let closed = tip_distance(&[1.0; 8]);
    assert!(closed < 0.9 * open, "closing brings the fingertips toward the object: {closed} vs {open}");

    let mut rgb = vec![0; (w * h * 3) as usize];
    draw_scene(&mut rgb, w, h, &[0.3; 8], 5);
    let data = encode_jpeg(&rgb, w, h, 90).unwrap();
    assert_eq!(&data[..2], &[0xFF, 0xD8]);
    let (dw, dh, pixels) = decode(&data);
    assert_eq!((dw, dh), (w as usize, h as usize));
    // The object's centre is red, the background grey.
    let px = |x: usize, y: usize| &pixels[(y * dw + x) * 3..(y * dw + x) * 3 + 3];
    let (ox, oy, _) = layout.object;
    let red = px(ox as usize, oy as usize);
    assert!(red[0] > 150 && red[1] < 90 && red[2] < 90, "{red:?}");
    let grey = px(3, 3);
    assert!(grey[0] > 150 && (grey[0] as i32 - grey[1] as i32).abs() < 20, "{grey:?}");
    // Frames of other slots differ (the counter strip), and other hands differ.
    let mut other = vec![0; rgb.len()];
    draw_scene(&mut other, w, h, &[0.3; 8], 6);
    assert_ne!(other, rgb);
    draw_scene(&mut other, w, h, &[1.2; 8], 5);
    assert_ne!(other, rgb);
}

#[test]
fn any_size_the_configuration_allows_draws() {
    for (w, h) in [(1000u32, 16u32), (16, 1000), (16, 16), (4096, 16)] {
        let mut rgb = vec![0; (w * h * 3) as usize];
        draw_scene(&mut rgb, w, h, &[2.0; 20], u64::MAX);
        assert!(encode_jpeg(&rgb, w, h, 50).is_ok(), "{w}x{h}");
    }
}

#[test]
fn bad_configurations_are_refused() {
    let keys = RigKeys::new("t").unwrap();
    assert!(CameraConfig { name: "wrist cam".into(), ..CameraConfig::new(keys.clone(), "x") }.validate().is_err());
    assert!(
        CameraConfig { latency_correction_ns: 2_000_000_000, ..CameraConfig::new(keys.clone(), "x") }
            .validate()
            .is_err()
    );
    assert!(CameraConfig::new(keys, "wrist").validate().is_ok());
}
