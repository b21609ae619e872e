//! Raw pixels for colour sampling (`GetPixels`) over a real socket: exactly the processed crop,
//! not the JPEG the stream carries.

use omicam::config::Config;
use omicam::jpeg::default_codec;
use omicam::net::EmbeddedServer;
use omicam::source::decode_image_file;
use omicam_protocol::pb::{self, envelope::Body};
use omicron_e2e::connect;

/// Serves one image file (a rendered `match-like` frame saved as a q95 JPEG); returns the
/// server and the image as the server decodes it.
fn serve_image(tag: &str) -> (EmbeddedServer, omicam::frame::RgbImage, std::path::PathBuf) {
    let path = omicron_e2e::rendered_still(tag);
    let server = omicron_e2e::start_still(&path, 20.0);
    let dir = path.parent().expect("dir").to_path_buf();
    (server, decode_image_file(&path).expect("decodes"), dir)
}

async fn get(client: &mut omicam::client::Client, rect: Option<pb::Rect>, max: u32) -> Body {
    client.request(Body::GetPixels(pb::GetPixels { rect, max_pixels: max, frame_number: 0 })).await.expect("a reply")
}

#[tokio::test]
async fn raw_pixels_are_the_processed_crop_exactly_and_differ_from_the_stream() {
    let (server, source, dir) = serve_image("exact");
    let crop = Config::default().vision.crop;
    let mut client = connect(server.addr()).await; // no token: sampling only reads
    let frame = client.next_frame().await.expect("a frame");
    let rect = pb::Rect { x: 300, y: 80, width: 120, height: 90 };
    let Body::Pixels(p) = get(&mut client, Some(rect), 0).await else { panic!("expected Pixels") };
    assert_eq!((p.columns, p.rows, p.step), (120, 90, 1));
    assert!(p.frame_number >= 1);
    let mut differs = 0usize;
    let jpeg = default_codec().decode(&frame.jpeg).expect("stream JPEG decodes");
    let mut worst = 0u8;
    for row in 0..90u32 {
        for col in 0..120u32 {
            let i = ((row * 120 + col) * 3) as usize;
            let got = [p.rgb[i], p.rgb[i + 1], p.rgb[i + 2]];
            let want = source.pixel(crop.x + rect.x + col, crop.y + rect.y + row);
            assert_eq!(got, want, "pixel ({}, {}) of the crop", rect.x + col, rect.y + row);
            let streamed = jpeg.pixel(rect.x + col, rect.y + row);
            let d = (0..3).map(|c| got[c].abs_diff(streamed[c])).max().unwrap_or(0);
            worst = worst.max(d);
            differs += usize::from(d > 0);
        }
    }
    eprintln!("the q{} stream differs from the raw pixels on {differs} of 10800, by up to {worst} levels", 60);
    assert!(differs > 0, "the raw pixels are not the stream's JPEG");
    // A large rectangle is subsampled to the cap; bad ones are refused by field.
    let Body::Pixels(big) = get(&mut client, Some(pb::Rect { x: 0, y: 0, width: 791, height: 711 }), 1000).await else {
        panic!("expected Pixels")
    };
    assert!(big.columns * big.rows <= 1000 && big.step > 1, "{}x{} step {}", big.columns, big.rows, big.step);
    assert_eq!(big.rgb.len() as u32, big.columns * big.rows * 3);
    for rect in [None, Some(pb::Rect { x: 900, y: 0, width: 5, height: 5 })] {
        let Body::Error(e) = get(&mut client, rect, 0).await else { panic!("expected a refusal") };
        assert_eq!(e.fields.first().map(|f| f.field.as_str()), Some("rect"), "{e:?}");
    }
    drop(server);
    let _ = std::fs::remove_dir_all(dir);
}

#[tokio::test]
async fn the_frame_a_client_shows_can_be_sampled_until_it_falls_out_of_the_ring() {
    // 10 fps: the ring of 8 holds 0.8 s, far longer than one request takes even on a loaded
    // machine, so the frame just received is still held when asked for.
    let server = omicron_e2e::start_scene("match-like", 10.0);
    let mut client = connect(server.addr()).await;
    let shown = client.next_frame().await.expect("a frame").frame_number;
    let ask = |n: u64| {
        Body::GetPixels(pb::GetPixels {
            rect: Some(pb::Rect { x: 10, y: 10, width: 4, height: 4 }),
            max_pixels: 0,
            frame_number: n,
        })
    };
    let Body::Pixels(p) = client.request(ask(shown)).await.expect("a reply") else { panic!("expected Pixels") };
    assert_eq!(p.frame_number, shown, "the frame asked for, not the newest");
    // Once RECENT_FRAMES newer frames are made, `shown` has fallen out of the ring: refused by
    // field, naming what is held.
    let ring = omicam::core::RECENT_FRAMES as u64;
    while client.next_frame().await.expect("a frame").frame_number < shown + ring {}
    let Body::Error(e) = client.request(ask(shown)).await.expect("a reply") else {
        panic!("frame {shown} is {ring} frames old and should have left the ring")
    };
    assert_eq!(e.fields[0].field, "frame_number", "{e:?}");
    assert!(e.fields[0].reason.contains(&format!("frame {shown} is not held")), "{e:?}");
    // A frame not made yet is refused the same way.
    let Body::Error(e) = client.request(ask(shown + 1_000_000)).await.expect("a reply") else {
        panic!("expected a refusal")
    };
    assert_eq!(e.fields[0].field, "frame_number", "{e:?}");
}
