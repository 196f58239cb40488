//! A V4L2 webcam as a [`Camera`]: capture at the device's native size in YUYV or MJPEG
//! (whichever it offers, YUYV first since it needs no decoding), convert to the
//! navigator's 320×240 gray, and stamp each frame with the driver's capture time.
//!
//! Built on `linux-video`, which talks to the kernel's V4L2 ioctls directly (the `v4l`
//! crate needs libclang for bindgen at build time; this one builds anywhere). Driver
//! timestamps are CLOCK_MONOTONIC; they are mapped onto the body's clock by the offset
//! measured at the first frame, so frame spacing is the driver's, free of our scheduling
//! jitter.

use std::path::{Path, PathBuf};

use linux_video::Device;
use linux_video::types::{BufferType, CapabilityFlag, ContentType, FourCc, In, Mmap, PixFormat};
use log::info;
use qualnav::drive::{BodyError, Camera, Clock, Frame};
use thiserror::Error;

use super::convert::{self, ConvertError};
use crate::clock::WallClock;

#[derive(Debug, Error)]
pub enum V4l2Error {
    #[error("camera {path}: no such device (is the webcam plugged in? see `ls /dev/video*`)")]
    Missing { path: PathBuf },
    #[error("camera {path}: permission denied (add yourself to the 'video' group)")]
    Permission { path: PathBuf },
    #[error("camera {path} is busy: another program is using it")]
    Busy { path: PathBuf },
    #[error("camera {path}: {what}: {source}")]
    Io {
        path: PathBuf,
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("{path} is not a video capture device with streaming I/O")]
    NotCapture { path: PathBuf },
    #[error("camera {path} offers no usable format (needs YUYV or MJPEG); it offers: {offered}")]
    NoFormat { path: PathBuf, offered: String },
    #[error("camera {path}: frame {sequence}: {source}")]
    Convert {
        path: PathBuf,
        sequence: u64,
        #[source]
        source: ConvertError,
    },
}

/// The pixel formats this camera can convert.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PixelFormat {
    Yuyv,
    Mjpeg,
}

/// Settings for [`V4l2Camera`].
#[derive(Clone, Debug)]
pub struct V4l2Config {
    /// The size frames are delivered at (the paper's 320×240).
    pub width: usize,
    pub height: usize,
    /// Capture buffers queued in the driver (few: stale frames add latency).
    pub buffers: usize,
}

impl Default for V4l2Config {
    fn default() -> Self {
        Self {
            width: 320,
            height: 240,
            buffers: 3,
        }
    }
}

/// An open, streaming V4L2 capture device.
pub struct V4l2Camera {
    path: PathBuf,
    // Field order matters: the stream must be dropped (buffers released) before the
    // device.
    stream: linux_video::Stream<In, Mmap>,
    _device: Device,
    format: PixelFormat,
    native: (usize, usize, usize),
    config: V4l2Config,
    clock: WallClock,
    /// Body time minus driver time, fixed at the first frame.
    offset_s: Option<f64>,
    frames: u64,
}

fn io_error(path: &Path, what: &'static str, source: std::io::Error) -> V4l2Error {
    match source.raw_os_error() {
        Some(2) | Some(19) | Some(6) => V4l2Error::Missing {
            path: path.to_path_buf(),
        },
        Some(13) | Some(1) => V4l2Error::Permission {
            path: path.to_path_buf(),
        },
        Some(16) => V4l2Error::Busy {
            path: path.to_path_buf(),
        },
        _ => V4l2Error::Io {
            path: path.to_path_buf(),
            what,
            source,
        },
    }
}

impl V4l2Camera {
    /// Opens `path`, picks a format and starts streaming. Timestamps are on `clock`.
    pub fn open(path: &Path, config: V4l2Config, clock: WallClock) -> Result<Self, V4l2Error> {
        if !path.exists() {
            return Err(V4l2Error::Missing {
                path: path.to_path_buf(),
            });
        }
        let device = Device::open(path).map_err(|e| io_error(path, "open", e))?;
        let caps = device
            .capabilities()
            .map_err(|e| io_error(path, "query capabilities", e))?;
        let flags = caps.device_capabilities();
        if !flags.contains(CapabilityFlag::VideoCapture)
            || !flags.contains(CapabilityFlag::Streaming)
        {
            return Err(V4l2Error::NotCapture {
                path: path.to_path_buf(),
            });
        }
        let mut offered = Vec::new();
        for desc in device.formats(BufferType::VideoCapture) {
            let desc = desc.map_err(|e| io_error(path, "list formats", e))?;
            offered.push(desc.pixel_format());
        }
        let chosen = [FourCc::Yuyv, FourCc::Mjpeg, FourCc::Jpeg]
            .into_iter()
            .find(|f| offered.contains(f))
            .ok_or_else(|| V4l2Error::NoFormat {
                path: path.to_path_buf(),
                offered: if offered.is_empty() {
                    "nothing".into()
                } else {
                    offered
                        .iter()
                        .map(|f| format!("{f:?}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                },
            })?;
        let mut fmt = device
            .format(BufferType::VideoCapture)
            .map_err(|e| io_error(path, "get format", e))?;
        {
            let pix = fmt
                .try_mut::<PixFormat>()
                .ok_or_else(|| V4l2Error::NotCapture {
                    path: path.to_path_buf(),
                })?;
            // Keep the native size; only the pixel format is ours to choose.
            pix.set_pixel_format(chosen);
        }
        device
            .set_format(&mut fmt)
            .map_err(|e| io_error(path, "set format", e))?;
        let pix = *fmt
            .try_ref::<PixFormat>()
            .ok_or_else(|| V4l2Error::NotCapture {
                path: path.to_path_buf(),
            })?;
        let format = match pix.pixel_format() {
            FourCc::Yuyv => PixelFormat::Yuyv,
            FourCc::Mjpeg | FourCc::Jpeg => PixelFormat::Mjpeg,
            other => {
                return Err(V4l2Error::NoFormat {
                    path: path.to_path_buf(),
                    offered: format!("{other:?} (after the driver adjusted the format)"),
                });
            }
        };
        let native = (
            pix.width() as usize,
            pix.height() as usize,
            pix.bytes_per_line() as usize,
        );
        let stream = device
            .stream::<In, Mmap>(ContentType::Video, config.buffers.max(2))
            .map_err(|e| io_error(path, "start streaming", e))?;
        info!(
            "camera {}: {:?} {}×{}, delivering {}×{} gray",
            path.display(),
            format,
            native.0,
            native.1,
            config.width,
            config.height
        );
        Ok(Self {
            path: path.to_path_buf(),
            stream,
            _device: device,
            format,
            native,
            config,
            clock,
            offset_s: None,
            frames: 0,
        })
    }

    pub fn pixel_format(&self) -> PixelFormat {
        self.format
    }

    /// Native width, height and bytes per line.
    pub fn native_size(&self) -> (usize, usize, usize) {
        self.native
    }

    fn grab(&mut self) -> Result<Frame, V4l2Error> {
        let buffer = self
            .stream
            .next()
            .map_err(|e| io_error(&self.path, "capture", e))?;
        let data = buffer.lock();
        let driver_s = data.timestamp::<std::time::Duration>().as_secs_f64();
        let sequence = u64::from(data.sequence());
        let bytes: &[u8] = data.as_ref();
        let (w, h, stride) = self.native;
        let gray = match self.format {
            PixelFormat::Yuyv => convert::yuyv_to_gray(bytes, w, h, stride),
            PixelFormat::Mjpeg => convert::mjpeg_to_gray(bytes),
        }
        .map_err(|source| V4l2Error::Convert {
            path: self.path.clone(),
            sequence,
            source,
        })?;
        drop(data);
        let image = convert::resize_gray(&gray, self.config.width, self.config.height);
        let now_s = self.clock.now_s();
        // A driver that leaves timestamps at zero gets our own clock instead.
        let time_s = if driver_s > 0.0 {
            let offset = *self.offset_s.get_or_insert(now_s - driver_s);
            driver_s + offset
        } else {
            now_s
        };
        self.frames += 1;
        Ok(Frame { time_s, image })
    }
}

impl Camera for V4l2Camera {
    fn next_frame(&mut self) -> Result<Option<Frame>, BodyError> {
        Ok(Some(self.grab()?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_device_is_a_clear_error() {
        let err = V4l2Camera::open(
            Path::new("/dev/video-qualnav-none"),
            V4l2Config::default(),
            WallClock::new(),
        )
        .err()
        .unwrap();
        assert!(matches!(err, V4l2Error::Missing { .. }));
        assert!(err.to_string().contains("/dev/video-qualnav-none"));
    }

    #[test]
    fn a_non_video_device_is_rejected() {
        // /dev/null is a character device but not a V4L2 one.
        let err = V4l2Camera::open(
            Path::new("/dev/null"),
            V4l2Config::default(),
            WallClock::new(),
        )
        .err()
        .unwrap();
        assert!(err.to_string().contains("/dev/null"), "{err}");
    }
}
