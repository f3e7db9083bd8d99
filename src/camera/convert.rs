//! Raw camera pixel formats to RGB8: packed YUYV (4:2:2, BT.601, limited or full range) and
//! MJPEG. Plain functions, no device code, so they are tested without a camera and
//! shared by the V4L source and anything else that meets these formats.

use thiserror::Error;

/// Bytes per pixel of packed YUYV: one luma byte, and a chroma byte shared by a pair.
pub const YUYV_BYTES_PER_PIXEL: usize = 2;
/// Bytes per pixel of RGB8.
pub const RGB_BYTES_PER_PIXEL: usize = 3;

/// Which code values a YCbCr source uses: the driver reports it (V4L2 quantization).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum YcbcrRange {
    /// BT.601 limited ("studio") range: luma 16..=235, chroma 16..=240 around 128;
    /// what V4L2 means by the default quantization of a YUV format.
    #[default]
    Limited,
    /// Full range: luma 0..=255, chroma 0..=255 around 128 (JPEG's, some webcams' YUYV).
    Full,
}

/// Fixed-point (×256) BT.601 YCbCr → RGB matrix of one range.
struct YcbcrMatrix {
    luma_offset: i32,
    luma_gain: i32,
    cr_to_red: i32,
    cb_to_green: i32,
    cr_to_green: i32,
    cb_to_blue: i32,
}

/// 1.164·(Y−16), 1.596·Cr, −0.392·Cb, −0.813·Cr, 2.017·Cb.
const LIMITED_RANGE: YcbcrMatrix = YcbcrMatrix {
    luma_offset: 16,
    luma_gain: 298,
    cr_to_red: 409,
    cb_to_green: -100,
    cr_to_green: -208,
    cb_to_blue: 516,
};

/// Y, 1.402·Cr, −0.344·Cb, −0.714·Cr, 1.772·Cb (JFIF).
const FULL_RANGE: YcbcrMatrix = YcbcrMatrix {
    luma_offset: 0,
    luma_gain: 256,
    cr_to_red: 359,
    cb_to_green: -88,
    cr_to_green: -183,
    cb_to_blue: 454,
};

const CHROMA_OFFSET: i32 = 128;
/// Half of the fixed-point unit, so the shift rounds to nearest instead of down.
const ROUNDING: i32 = 128;
const FIXED_POINT_SHIFT: u32 = 8;

/// Why raw camera bytes could not be turned into an RGB image.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum ConvertError {
    /// YUYV pairs pixels, so an odd width has no valid layout.
    #[error("YUYV needs an even width, found {width}")]
    OddWidth {
        /// The width that was asked for.
        width: u32,
    },
    /// A row stride shorter than the row itself.
    #[error("YUYV row stride {stride} is shorter than a {width}-pixel row ({row} bytes)")]
    StrideTooShort {
        /// Bytes from one row's start to the next, as the driver reported.
        stride: usize,
        /// The image width, pixels.
        width: u32,
        /// Bytes a row of that width needs.
        row: usize,
    },
    /// The buffer does not hold the whole image.
    #[error("{format} frame of {width}x{height} needs {expected} bytes, found {found}")]
    TooShort {
        /// "YUYV" or another raw format name.
        format: &'static str,
        /// The image width, pixels.
        width: u32,
        /// The image height, pixels.
        height: u32,
        /// Bytes needed.
        expected: usize,
        /// Bytes delivered.
        found: usize,
    },
    /// The JPEG decoder rejected the data.
    #[error("MJPEG frame does not decode: {reason}")]
    Jpeg {
        /// The decoder's message.
        reason: String,
    },
    /// A JPEG that stops before its end-of-image marker: the USB transfer lost its
    /// tail (decoders fill the missing rows with grey instead of failing).
    #[error("MJPEG frame of {length} bytes is truncated (no end-of-image marker)")]
    TruncatedJpeg {
        /// Bytes delivered.
        length: usize,
    },
    /// A JPEG that decodes, but to another size than the stream was set to.
    #[error("MJPEG frame is {found_width}x{found_height}, the stream is {width}x{height}")]
    WrongSize {
        /// The stream's width.
        width: u32,
        /// The stream's height.
        height: u32,
        /// The decoded image's width.
        found_width: u32,
        /// The decoded image's height.
        found_height: u32,
    },
}

/// One BT.601 limited-range YCbCr sample to RGB8.
pub fn ycbcr_to_rgb(y: u8, cb: u8, cr: u8) -> [u8; 3] {
    ycbcr_in_range_to_rgb(YcbcrRange::Limited, y, cb, cr)
}

/// One BT.601 YCbCr sample of `range` to RGB8.
pub fn ycbcr_in_range_to_rgb(range: YcbcrRange, y: u8, cb: u8, cr: u8) -> [u8; 3] {
    let m = match range {
        YcbcrRange::Limited => &LIMITED_RANGE,
        YcbcrRange::Full => &FULL_RANGE,
    };
    let c = m.luma_gain * (i32::from(y) - m.luma_offset);
    let d = i32::from(cb) - CHROMA_OFFSET;
    let e = i32::from(cr) - CHROMA_OFFSET;
    let channel = |v: i32| ((v + ROUNDING) >> FIXED_POINT_SHIFT).clamp(0, 255) as u8;
    [
        channel(c + m.cr_to_red * e),
        channel(c + m.cb_to_green * d + m.cr_to_green * e),
        channel(c + m.cb_to_blue * d),
    ]
}

/// Packed YUYV (Y0 U Y1 V per pixel pair) to row-major RGB8.
///
/// `stride` is the driver's bytes per line (≥ `width * 2`; drivers may pad rows). The
/// last row needs only `width * 2` bytes, so a buffer cut right after it is accepted.
pub fn yuyv_to_rgb(
    yuyv: &[u8],
    width: u32,
    height: u32,
    stride: usize,
    range: YcbcrRange,
) -> Result<Vec<u8>, ConvertError> {
    if !width.is_multiple_of(2) {
        return Err(ConvertError::OddWidth { width });
    }
    let row = width as usize * YUYV_BYTES_PER_PIXEL;
    if stride < row {
        return Err(ConvertError::StrideTooShort { stride, width, row });
    }
    let rows = height as usize;
    let expected = if rows == 0 {
        0
    } else {
        stride * (rows - 1) + row
    };
    if yuyv.len() < expected {
        return Err(ConvertError::TooShort {
            format: "YUYV",
            width,
            height,
            expected,
            found: yuyv.len(),
        });
    }
    let mut rgb = Vec::with_capacity(width as usize * rows * RGB_BYTES_PER_PIXEL);
    for line in yuyv.chunks(stride.max(1)).take(rows) {
        // `chunks` may give a short last line; the length check above guarantees `row`.
        for quad in line[..row].chunks_exact(4) {
            let (y0, u, y1, v) = (quad[0], quad[1], quad[2], quad[3]);
            rgb.extend_from_slice(&ycbcr_in_range_to_rgb(range, y0, u, v));
            rgb.extend_from_slice(&ycbcr_in_range_to_rgb(range, y1, u, v));
        }
    }
    Ok(rgb)
}

/// JPEG's start-of-image and end-of-image markers.
const JPEG_START: [u8; 2] = [0xFF, 0xD8];
const JPEG_END: [u8; 2] = [0xFF, 0xD9];

/// Checks that `jpeg` is whole: it starts with start-of-image and, after the zero
/// padding some cameras append up to the buffer's end, ends with end-of-image.
pub fn check_jpeg_whole(jpeg: &[u8]) -> Result<(), ConvertError> {
    if !jpeg.starts_with(&JPEG_START) {
        return Err(ConvertError::Jpeg {
            reason: format!("{} bytes without a start-of-image marker", jpeg.len()),
        });
    }
    let padding = jpeg.iter().rev().take_while(|&&b| b == 0).count();
    if jpeg[..jpeg.len() - padding].ends_with(&JPEG_END) {
        Ok(())
    } else {
        Err(ConvertError::TruncatedJpeg { length: jpeg.len() })
    }
}

/// One MJPEG frame (a complete JPEG) to RGB8, checked against the stream's size.
pub fn mjpeg_to_rgb(jpeg: &[u8], width: u32, height: u32) -> Result<Vec<u8>, ConvertError> {
    check_jpeg_whole(jpeg)?;
    let image = image::load_from_memory_with_format(jpeg, image::ImageFormat::Jpeg)
        .map_err(|e| ConvertError::Jpeg {
            reason: e.to_string(),
        })?
        .into_rgb8();
    if image.width() != width || image.height() != height {
        return Err(ConvertError::WrongSize {
            width,
            height,
            found_width: image.width(),
            found_height: image.height(),
        });
    }
    Ok(image.into_raw())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [u8; 3], b: [u8; 3], tolerance: u8) -> bool {
        a.iter().zip(b).all(|(x, y)| x.abs_diff(y) <= tolerance)
    }

    #[test]
    fn limited_range_extremes_map_to_full_range() {
        assert_eq!(ycbcr_to_rgb(16, 128, 128), [0, 0, 0]);
        assert_eq!(ycbcr_to_rgb(235, 128, 128), [255, 255, 255]);
        // Below black and above white clip instead of wrapping.
        assert_eq!(ycbcr_to_rgb(0, 128, 128), [0, 0, 0]);
        assert_eq!(ycbcr_to_rgb(255, 128, 128), [255, 255, 255]);
        let grey = ycbcr_to_rgb(126, 128, 128);
        assert_eq!(grey, [128, 128, 128]);
    }

    #[test]
    fn bt601_primaries() {
        // BT.601 limited-range codes of the 75%-free primaries (ITU-R BT.601 table).
        assert!(close(ycbcr_to_rgb(81, 90, 240), [255, 0, 0], 2));
        assert!(close(ycbcr_to_rgb(145, 54, 34), [0, 255, 0], 2));
        assert!(close(ycbcr_to_rgb(41, 240, 110), [0, 0, 255], 2));
    }

    #[test]
    fn full_range_codes_reach_black_and_white_where_limited_ones_clip() {
        let full = |y, cb, cr| ycbcr_in_range_to_rgb(YcbcrRange::Full, y, cb, cr);
        assert_eq!(full(0, 128, 128), [0, 0, 0]);
        assert_eq!(full(255, 128, 128), [255, 255, 255]);
        // Mid-grey: full-range 128 is grey 128; read as limited it would be 130.
        assert_eq!(full(128, 128, 128), [128, 128, 128]);
        assert_eq!(ycbcr_to_rgb(128, 128, 128), [130, 130, 130]);
        // JFIF red (255, 0, 0) is Y 76, Cb 85, Cr 255.
        assert!(close(full(76, 85, 255), [255, 0, 0], 2));
        // The same full-range YUYV pair through the converter.
        let yuyv = [0, 128, 255, 128];
        assert_eq!(
            yuyv_to_rgb(&yuyv, 2, 1, 4, YcbcrRange::Full).unwrap(),
            [0, 0, 0, 255, 255, 255]
        );
        assert_eq!(
            yuyv_to_rgb(&yuyv, 2, 1, 4, YcbcrRange::Limited).unwrap(),
            [0, 0, 0, 255, 255, 255]
        );
        let grey = [100, 128, 100, 128];
        assert_ne!(
            yuyv_to_rgb(&grey, 2, 1, 4, YcbcrRange::Full),
            yuyv_to_rgb(&grey, 2, 1, 4, YcbcrRange::Limited)
        );
    }

    #[test]
    fn yuyv_pairs_share_chroma_and_honour_stride() {
        // 2x2 image, stride 6 (2 padding bytes per row).
        let yuyv = [
            16, 128, 235, 128, 0xAA, 0xAA, // row 0: black, white, padding
            81, 90, 81, 240, // row 1: red, red (last row without padding)
        ];
        let rgb = yuyv_to_rgb(&yuyv, 2, 2, 6, YcbcrRange::Limited).unwrap();
        assert_eq!(rgb.len(), 12);
        assert_eq!(&rgb[0..6], &[0, 0, 0, 255, 255, 255]);
        assert!(close([rgb[6], rgb[7], rgb[8]], [255, 0, 0], 2));
        assert_eq!(&rgb[6..9], &rgb[9..12]);
    }

    #[test]
    fn yuyv_rejects_bad_layouts_with_numbers() {
        assert_eq!(
            yuyv_to_rgb(&[0; 16], 3, 2, 6, YcbcrRange::Limited),
            Err(ConvertError::OddWidth { width: 3 })
        );
        assert_eq!(
            yuyv_to_rgb(&[0; 16], 4, 2, 6, YcbcrRange::Limited)
                .unwrap_err()
                .to_string(),
            "YUYV row stride 6 is shorter than a 4-pixel row (8 bytes)"
        );
        assert_eq!(
            yuyv_to_rgb(&[0; 4096], 640, 480, 1280, YcbcrRange::Limited)
                .unwrap_err()
                .to_string(),
            "YUYV frame of 640x480 needs 614400 bytes, found 4096"
        );
    }

    #[test]
    fn mjpeg_decodes_and_checks_size() {
        let mut pixels = Vec::new();
        for _ in 0..(16 * 8) {
            pixels.extend_from_slice(&[200, 40, 40]);
        }
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 95)
            .encode(&pixels, 16, 8, image::ExtendedColorType::Rgb8)
            .unwrap();
        let rgb = mjpeg_to_rgb(&jpeg, 16, 8).unwrap();
        assert_eq!(rgb.len(), 16 * 8 * 3);
        assert!(close([rgb[0], rgb[1], rgb[2]], [200, 40, 40], 6));
        assert_eq!(
            mjpeg_to_rgb(&jpeg, 32, 8),
            Err(ConvertError::WrongSize {
                width: 32,
                height: 8,
                found_width: 16,
                found_height: 8
            })
        );
        assert!(matches!(
            mjpeg_to_rgb(b"not a jpeg", 16, 8),
            Err(ConvertError::Jpeg { .. })
        ));
        // A frame cut off in transfer is refused, whether or not the decoder would
        // have filled in the rest; zero padding after a whole one is not a cut.
        let cut = jpeg.len() * 2 / 3;
        assert_eq!(
            mjpeg_to_rgb(&jpeg[..cut], 16, 8),
            Err(ConvertError::TruncatedJpeg { length: cut })
        );
        let mut padded = jpeg.clone();
        padded.extend_from_slice(&[0; 64]);
        assert_eq!(
            mjpeg_to_rgb(&padded, 16, 8).map(|rgb| rgb.len()),
            Ok(16 * 8 * 3)
        );
    }
}
