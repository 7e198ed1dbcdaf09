//! Runs the corner detector on a PNG and prints the corners: `detect_png FILE`.
fn main() -> anyhow::Result<()> {
    let path = std::env::args().nth(1).ok_or_else(|| anyhow::anyhow!("usage: detect_png FILE"))?;
    let img = image::open(&path)?.to_luma8();
    let mut det = stereo_servo::vision::CornerDetector::default();
    match det.detect(&img) {
        Ok(q) => println!("{:?}", q),
        Err(e) => println!("{e}"),
    }
    Ok(())
}
