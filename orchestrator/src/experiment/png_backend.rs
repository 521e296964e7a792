//! A plotters backend that draws into an OpenCV image, for the PNG figures.
//!
//! plotters' own bitmap backend needs a font file for text (font-kit or ab_glyph), and a
//! fresh machine may have none. OpenCV, which the project links anyway, has its vector
//! (Hershey) fonts built in, and its anti-aliased lines and polygons: so the PNGs need no
//! font, no image codec crate and no asset. Hershey fonts cover ASCII only: figure text
//! stays ASCII.

use opencv::core::{self, Mat, Point, Scalar, Vector};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc};
use plotters::backend::DrawingBackend;
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind, FontTransform,
};
use std::path::Path;

/// The Hershey face of all text.
const FONT: i32 = imgproc::FONT_HERSHEY_SIMPLEX;
/// Pixels of plotters font size per unit of Hershey scale (a scale-1 simplex capital is
/// ~22 px tall; plotters sizes are ~1.4 capital heights).
const PX_PER_SCALE: f64 = 30.0;

type Error = DrawingErrorKind<opencv::Error>;

fn cv(e: opencv::Error) -> Error {
    DrawingErrorKind::DrawingError(e)
}

/// A white `width x height` BGR image to draw on.
pub fn canvas(width: u32, height: u32) -> opencv::Result<Mat> {
    Mat::new_rows_cols_with_default(
        height as i32,
        width as i32,
        core::CV_8UC3,
        Scalar::all(255.0),
    )
}

/// Writes an image as a PNG file.
pub fn save_png(img: &Mat, path: &Path) -> Result<(), String> {
    let file = path.to_string_lossy();
    // Plots are mostly flat colour: the slowest, smallest compression is still quick.
    let params: Vector<i32> = [imgcodecs::IMWRITE_PNG_COMPRESSION, 9]
        .into_iter()
        .collect();
    match imgcodecs::imwrite(&*file, img, &params) {
        Ok(true) => Ok(()),
        Ok(false) => Err(format!("{file}: OpenCV could not write the PNG")),
        Err(e) => Err(format!("{file}: {e}")),
    }
}

/// plotters drawing on a borrowed BGR image (borrowed, so that the caller gets the image
/// back when the drawing area is dropped).
pub struct MatBackend<'a> {
    img: &'a mut Mat,
    size: (u32, u32),
}

impl<'a> MatBackend<'a> {
    pub fn new(img: &'a mut Mat) -> Self {
        let size = (img.cols().max(0) as u32, img.rows().max(0) as u32);
        Self { img, size }
    }

    /// Draws with `draw` in `color`, blending when the colour is translucent.
    fn paint(
        &mut self,
        color: BackendColor,
        draw: impl FnOnce(&mut Mat, Scalar) -> opencv::Result<()>,
    ) -> Result<(), Error> {
        let (r, g, b) = color.rgb;
        let scalar = Scalar::new(f64::from(b), f64::from(g), f64::from(r), 0.0);
        if color.alpha <= 0.0 {
            return Ok(());
        }
        if color.alpha >= 0.999 {
            return draw(self.img, scalar).map_err(cv);
        }
        // Rare (legend boxes): blend a full layer.
        let mut layer = self.img.try_clone().map_err(cv)?;
        draw(&mut layer, scalar).map_err(cv)?;
        let mut out = Mat::default();
        core::add_weighted(
            &layer,
            color.alpha,
            &*self.img,
            1.0 - color.alpha,
            0.0,
            &mut out,
            -1,
        )
        .map_err(cv)?;
        *self.img = out;
        Ok(())
    }
}

fn pt((x, y): BackendCoord) -> Point {
    Point::new(x, y)
}

/// OpenCV's thickness argument: `FILLED`, else the style's stroke width (at least 1 px).
fn thickness<S: BackendStyle>(style: &S, fill: bool) -> i32 {
    if fill {
        imgproc::FILLED
    } else {
        style.stroke_width().max(1) as i32
    }
}

/// A path as OpenCV's list of contours; `None` with fewer than `min` points.
fn contour(
    path: impl IntoIterator<Item = BackendCoord>,
    min: usize,
) -> Option<Vector<Vector<Point>>> {
    let pts: Vector<Point> = path.into_iter().map(pt).collect();
    (pts.len() >= min).then(|| std::iter::once(pts).collect())
}

/// Blends `rgb` with weight `alpha` into the BGR pixel `px`.
fn blend(px: &mut core::Vec3b, (r, g, b): (u8, u8, u8), alpha: f64) {
    for (c, v) in [b, g, r].into_iter().enumerate() {
        px[c] = (f64::from(px[c]) * (1.0 - alpha) + f64::from(v) * alpha).round() as u8;
    }
}

/// Hershey scale and the text's (width, height including descenders), px. plotters lays
/// out some text (legend boxes) with its own font-less width estimate, not the backend's:
/// the scale is capped so that the text is never wider than that estimate.
fn text_box<S: BackendTextStyle>(text: &str, style: &S) -> opencv::Result<(f64, i32, i32)> {
    let mut scale = (style.size() / PX_PER_SCALE).max(0.2);
    let mut base = 0;
    let unit = imgproc::get_text_size(text, FONT, 1.0, 1, &mut base)?;
    if let Ok(((x0, _), (x1, _))) = style.layout_box(text)
        && unit.width > 0
    {
        scale = scale.min(f64::from(x1 - x0) / f64::from(unit.width));
    }
    let scale = scale.max(0.2);
    let s = imgproc::get_text_size(text, FONT, scale, 1, &mut base)?;
    Ok((scale, s.width, s.height + base))
}

impl DrawingBackend for MatBackend<'_> {
    type ErrorType = opencv::Error;

    fn get_size(&self) -> (u32, u32) {
        self.size
    }

    fn ensure_prepared(&mut self) -> Result<(), Error> {
        Ok(())
    }

    fn present(&mut self) -> Result<(), Error> {
        Ok(())
    }

    fn draw_pixel(&mut self, point: BackendCoord, color: BackendColor) -> Result<(), Error> {
        let (x, y) = point;
        if x < 0 || y < 0 || x >= self.size.0 as i32 || y >= self.size.1 as i32 {
            return Ok(());
        }
        let px = self.img.at_2d_mut::<core::Vec3b>(y, x).map_err(cv)?;
        blend(px, color.rgb, color.alpha.clamp(0.0, 1.0));
        Ok(())
    }

    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), Error> {
        let t = thickness(style, false);
        self.paint(style.color(), |img, c| {
            imgproc::line(img, pt(from), pt(to), c, t, imgproc::LINE_AA, 0)
        })
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), Error> {
        let t = thickness(style, fill);
        let rect = core::Rect::from_points(pt(upper_left), pt(bottom_right));
        self.paint(style.color(), |img, c| {
            imgproc::rectangle(img, rect, c, t, imgproc::LINE_8, 0)
        })
    }

    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), Error> {
        let Some(all) = contour(path, 2) else {
            return Ok(());
        };
        let t = thickness(style, false);
        self.paint(style.color(), |img, c| {
            imgproc::polylines(img, &all, false, c, t, imgproc::LINE_AA, 0)
        })
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), Error> {
        let t = thickness(style, fill);
        self.paint(style.color(), |img, c| {
            imgproc::circle(img, pt(center), radius as i32, c, t, imgproc::LINE_AA, 0)
        })
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), Error> {
        let Some(all) = contour(vert, 3) else {
            return Ok(());
        };
        self.paint(style.color(), |img, c| {
            imgproc::fill_poly(img, &all, c, imgproc::LINE_AA, 0, Point::new(0, 0))
        })
    }

    fn draw_text<TStyle: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &TStyle,
        pos: BackendCoord,
    ) -> Result<(), Error> {
        let color = style.color();
        if color.alpha <= 0.0 || text.is_empty() {
            return Ok(());
        }
        let (scale, w, h) = text_box(text, style).map_err(cv)?;
        // The text alone as an 8-bit coverage mask, then turned as the style says.
        let mut mask = Mat::zeros(h.max(1), w.max(1), core::CV_8UC1)
            .and_then(|m| m.to_mat())
            .map_err(cv)?;
        let mut base = 0;
        let ascent = imgproc::get_text_size(text, FONT, scale, 1, &mut base)
            .map_err(cv)?
            .height;
        imgproc::put_text(
            &mut mask,
            text,
            Point::new(0, ascent),
            FONT,
            scale,
            Scalar::all(255.0),
            1,
            imgproc::LINE_AA,
            false,
        )
        .map_err(cv)?;
        let trans = style.transform();
        let rotation = match trans {
            FontTransform::None => None,
            FontTransform::Rotate90 => Some(core::ROTATE_90_CLOCKWISE),
            FontTransform::Rotate180 => Some(core::ROTATE_180),
            FontTransform::Rotate270 => Some(core::ROTATE_90_COUNTERCLOCKWISE),
        };
        if let Some(code) = rotation {
            let mut turned = Mat::default();
            core::rotate(&mask, &mut turned, code).map_err(cv)?;
            mask = turned;
        }
        // Anchor as plotters' default text drawing: offsets in the unturned text frame.
        let dx = match style.anchor().h_pos {
            HPos::Left => 0,
            HPos::Right => -w,
            HPos::Center => -w / 2,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0,
            VPos::Center => -h / 2,
            VPos::Bottom => -h,
        };
        let corners = [(dx, dy), (dx + w, dy + h)].map(|(x, y)| trans.transform(x, y));
        let left = pos.0 + corners[0].0.min(corners[1].0);
        let top = pos.1 + corners[0].1.min(corners[1].1);
        let (iw, ih) = (self.size.0 as i32, self.size.1 as i32);
        for my in 0..mask.rows() {
            for mx in 0..mask.cols() {
                let m = *mask.at_2d::<u8>(my, mx).map_err(cv)?;
                let (x, y) = (left + mx, top + my);
                if m == 0 || x < 0 || y < 0 || x >= iw || y >= ih {
                    continue;
                }
                let px = self.img.at_2d_mut::<core::Vec3b>(y, x).map_err(cv)?;
                blend(px, color.rgb, color.alpha * f64::from(m) / 255.0);
            }
        }
        Ok(())
    }

    fn estimate_text_size<TStyle: BackendTextStyle>(
        &self,
        text: &str,
        style: &TStyle,
    ) -> Result<(u32, u32), Error> {
        let (_, w, h) = text_box(text, style).map_err(cv)?;
        Ok((w.max(0) as u32, h.max(0) as u32))
    }
}
