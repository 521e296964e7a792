//! Saving rendered frames for people to look at (`myoflow sim snapshot`).

use std::path::{Path, PathBuf};

use opencv::core::{Mat, Vec3b, Vector};
use opencv::imgcodecs;

/// Why an image could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    #[error("{}: image buffer holds {got} bytes, expected {expected} ({width}x{height} BGR8)", .path.display())]
    BufferSize {
        path: PathBuf,
        expected: usize,
        got: usize,
        width: u32,
        height: u32,
    },
    #[error("{}: cannot write the PNG: {reason}", .path.display())]
    Write { path: PathBuf, reason: String },
}

/// Writes a BGR8 image (stride = width * 3) as PNG.
pub fn write_png(path: &Path, bgr: &[u8], width: u32, height: u32) -> Result<(), ImageError> {
    let write_err = |reason: String| ImageError::Write {
        path: path.to_path_buf(),
        reason,
    };
    let expected = width as usize * height as usize * 3;
    let (Ok(rows), Ok(cols)) = (i32::try_from(height), i32::try_from(width)) else {
        return Err(write_err(format!(
            "image size {width}x{height} does not fit OpenCV"
        )));
    };
    if bgr.len() != expected || expected == 0 {
        return Err(ImageError::BufferSize {
            path: path.to_path_buf(),
            expected,
            got: bgr.len(),
            width,
            height,
        });
    }
    let mat = Mat::new_rows_cols_with_bytes::<Vec3b>(rows, cols, bgr)
        .map_err(|e| write_err(e.message))?;
    let written =
        imgcodecs::imwrite(path, &mat, &Vector::<i32>::new()).map_err(|e| write_err(e.message))?;
    if !written {
        return Err(write_err(
            "OpenCV's imwrite reported failure (directory missing or not writable?)".to_string(),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::prelude::*;

    #[test]
    fn png_round_trips_the_pixels() {
        let dir = std::env::temp_dir().join(format!("myoflow-png-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("x.png");
        let (w, h) = (7u32, 5u32);
        let img: Vec<u8> = (0..w * h * 3).map(|i| (i * 37 % 251) as u8).collect();
        write_png(&path, &img, w, h).unwrap();
        let back = imgcodecs::imread(&path, imgcodecs::IMREAD_COLOR).unwrap();
        assert_eq!(back.data_bytes().unwrap(), &img[..]);
        let err = write_png(&path, &img[1..], w, h).unwrap_err();
        assert!(matches!(err, ImageError::BufferSize { .. }), "{err}");
        let err = write_png(&dir.join("no-such-dir/x.png"), &img, w, h).unwrap_err();
        assert!(err.to_string().contains("no-such-dir"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
