//! Prints a block of gray pixels of a PNG: `pixdump FILE X0 Y0 X1 Y1 STEP`.
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let img = image::open(&a[1]).unwrap().to_luma8();
    let n = |i: usize| a[i].parse::<u32>().unwrap();
    let (x0, y0, x1, y1, s) = (n(2), n(3), n(4), n(5), n(6));
    for y in (y0..y1).step_by(s as usize) {
        let row: Vec<String> = (x0..x1).step_by(s as usize).map(|x| format!("{:3}", img.get_pixel(x, y)[0])).collect();
        println!("{y:4}: {}", row.join(" "));
    }
}
