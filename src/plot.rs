//! Shared plotting plumbing: the embedded font (plotters draws text with ab_glyph and needs one
//! registered) and PNG output through an RGB buffer encoded with `image` and written
//! atomically (a kill never leaves a partial plot).

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;

/// DejaVu Sans, shipped in assets/fonts (licence there).
static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// Registers the embedded font as "sans-serif" (once per process).
pub fn ensure_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is valid (tested); an error here would only mean no text in plots.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Draws the series legend of `chart` at `position` in the house style: 13 px labels in a
/// translucent white box with a black border.
pub fn legend<'a, DB, CT>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    DB: DrawingBackend + 'a,
    CT: plotters::coord::CoordTranslate,
{
    chart
        .configure_series_labels()
        .position(position)
        .label_font(("sans-serif", 13))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
}

/// Errors of drawing or saving a plot.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// plotters failed.
    #[error("plot {file}: drawing failed: {message}")]
    Draw {
        /// The plot file.
        file: String,
        /// plotters' message.
        message: String,
    },
    /// The PNG could not be encoded.
    #[error("plot {file}: cannot encode: {source}")]
    Write {
        /// The plot file.
        file: String,
        /// The image error.
        #[source]
        source: image::ImageError,
    },
    /// The PNG could not be written.
    #[error(transparent)]
    Save(#[from] crate::output::safe::WriteError),
}

/// A white background, `draw`, then the backend's flush: plotters' message on failure.
fn paint<'b, DB, F>(root: &DrawingArea<DB, plotters::coord::Shift>, draw: F) -> Result<(), String>
where
    DB: DrawingBackend + 'b,
    F: FnOnce(
        DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), Box<dyn std::error::Error + 'b>>,
{
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    draw(root.clone()).map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

/// Draws into a `width` x `height` RGB buffer with `draw` and saves it as PNG at `path`
/// (encoded in memory, then written through a temporary and renamed).
pub fn png<F>(path: &Path, width: u32, height: u32, draw: F) -> Result<(), PlotError>
where
    F: FnOnce(
        DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    ) -> Result<(), Box<dyn std::error::Error + '_>>,
{
    ensure_font();
    let file = path.display().to_string();
    let mut buf = vec![255u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        paint(&root, draw).map_err(|message| PlotError::Draw {
            file: file.clone(),
            message,
        })?;
    }
    let img = image::RgbImage::from_raw(width, height, buf).expect("buffer size");
    let mut png = std::io::Cursor::new(Vec::new());
    img.write_to(&mut png, image::ImageFormat::Png)
        .map_err(|source| PlotError::Write { file, source })?;
    Ok(crate::output::safe::write_atomic(path, png.get_ref())?)
}

/// Draws a `width` x `height` plot with `draw` as SVG text to inline in HTML (report.html):
/// text stays text, and the `xmlns` attribute (a URL, not needed inline in HTML) is left out.
pub fn svg<F>(label: &str, width: u32, height: u32, draw: F) -> Result<String, PlotError>
where
    F: FnOnce(
        DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    ) -> Result<(), Box<dyn std::error::Error + '_>>,
{
    ensure_font();
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (width, height)).into_drawing_area();
        paint(&root, draw).map_err(|message| PlotError::Draw {
            file: label.to_string(),
            message,
        })?;
    }
    Ok(buf.replacen(" xmlns=\"http://www.w3.org/2000/svg\"", "", 1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_text_with_the_embedded_font() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.png");
        png(&path, 200, 100, |root| {
            root.draw(&Text::new("angle 12.3°", (10, 40), ("sans-serif", 20)))?;
            Ok(())
        })
        .unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (200, 100));
        let dark = img.pixels().filter(|p| p.0[0] < 128).count();
        assert!(dark > 50, "text was drawn: {dark} dark pixels");
    }
}
