//! The [`Recorder`]: the recording stream and its sinks, the logging helpers the
//! entities use, and the end of a recording.

use std::path::PathBuf;
use std::time::Duration;

use qualnav::image::GrayImage;
use qualnav::klt::Point;
use qualnav_files::Staged;
use rerun::log::ChunkBatcherConfig;
use rerun::sink::{FileSink, GrpcSink, LogSink};
use rerun::{AsComponents, RecordingStream, RecordingStreamBuilder};

use super::entities::Path3;
use super::replay::{MilestoneViews, ReplayTrack};
use super::{Phase, RecordingError, RecordingOptions, blueprint, file, viewer_on_path};
use crate::metrics::Polyline;
use crate::runner::TrialResult;

/// JPEG quality of the camera images. The frames are 320×240 gray with sensor noise:
/// raw they take 77 kB each, which made a full indoor-lab trial (5,350 frames) 0.4 GB.
/// At this quality a textured frame takes 6–9 kB, and a full indoor-lab recording stays
/// under 60 MB (at quality 70 it was 65 MB); the corners the tracker selects and the
/// texture around them stay sharp (blocking shows only in flat regions, where no feature
/// is selected), and higher qualities mostly spend their bytes on the sensor noise.
pub const JPEG_QUALITY: u8 = 60;

/// How a recording that only goes to a file is cut into chunks. Each chunk holds one
/// entity's rows and carries its own schema (about 1 kB compressed), and a trial logs
/// some 70 entities per frame (scalars, one series per feature, images): Rerun's default
/// (a chunk per entity every 200 ms of wall time) would spend more on schemas than on the
/// images. Cut by size only (8 MiB of rows, some 500 frames), every chunk is large; a
/// viewer spawned live keeps Rerun's default, which shows the frames as they come.
const FILE_BATCHING: ChunkBatcherConfig = ChunkBatcherConfig {
    flush_tick: Duration::from_secs(3600),
    flush_num_bytes: 8 * 1024 * 1024,
    ..ChunkBatcherConfig::DEFAULT
};

/// A gray image as a baseline JPEG.
pub fn encode_jpeg(image: &GrayImage) -> Result<Vec<u8>, String> {
    let mut jpeg = Vec::with_capacity(16 * 1024);
    let (width, height) = (
        u32::try_from(image.width()).map_err(|e| e.to_string())?,
        u32::try_from(image.height()).map_err(|e| e.to_string())?,
    );
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, JPEG_QUALITY)
        .encode(image.pixels(), width, height, image::ExtendedColorType::L8)
        .map_err(|e| format!("JPEG-encoding a {width}×{height} frame: {e}"))?;
    Ok(jpeg)
}

/// Records a trial (see the module docs for what and where).
pub struct Recorder {
    pub(super) rec: RecordingStream,
    /// (destination, temporary file) when writing a file; the temporary is removed when
    /// dropped uncommitted.
    file: Option<(PathBuf, Staged)>,
    pub(super) image_every: u64,
    /// Milestone-image positions of each segment's stored features.
    pub(super) milestones: Vec<Vec<Point>>,
    /// The taught path on the floor, for the error against it.
    pub(super) taught: Option<Polyline>,
    pub(super) teach_path: Path3,
    pub(super) replay: ReplayTrack,
    pub(super) views: MilestoneViews,
    /// The first logging error; logging goes on, `finish` reports it.
    error: Option<String>,
    finished: bool,
}

impl Recorder {
    /// Starts a recording named after the trial. With `options.spawn_viewer`, the
    /// viewer must be on PATH (else [`RecordingError::ViewerNotFound`]); with
    /// `options.file`, the file's directory must exist (else [`RecordingError::Write`],
    /// and nothing is created) and a hidden temporary file is opened beside it.
    pub fn new(trial_name: &str, options: &RecordingOptions) -> Result<Recorder, RecordingError> {
        let mut sinks: Vec<Box<dyn LogSink>> = Vec::new();
        let mut file = None;
        if let Some(path) = &options.file {
            let staged = file::begin(path)?;
            let sink = FileSink::new(staged.temp_path()).map_err(|e| RecordingError::File {
                path: path.clone(),
                message: e.to_string(),
            })?;
            sinks.push(Box::new(sink));
            file = Some((path.clone(), staged));
        }
        if options.spawn_viewer {
            if viewer_on_path().is_none() {
                return Err(RecordingError::ViewerNotFound);
            }
            let spawned = rerun::spawn(&rerun::SpawnOptions::default())
                .map_err(|e| RecordingError::Spawn(e.to_string()))?;
            let uri: rerun::external::re_uri::ProxyUri =
                format!("rerun+http://127.0.0.1:{}/proxy", spawned.port)
                    .parse()
                    .map_err(|e| RecordingError::Spawn(format!("viewer address: {e}")))?;
            sinks.push(Box::new(GrpcSink::new(uri)));
        }
        if sinks.is_empty() {
            return Err(RecordingError::Stream(
                "a recording needs a file or a viewer".into(),
            ));
        }
        let mut builder = RecordingStreamBuilder::new("qualnav").recording_name(trial_name);
        if !options.spawn_viewer {
            builder = builder.batcher_config(FILE_BATCHING);
        }
        let rec = builder
            // Not switched off by RERUN=off: the user asked for this recording.
            .enabled(true)
            .set_sinks(sinks)
            .map_err(|e| RecordingError::Stream(e.to_string()))?;
        // Simulation time only: no wall-clock `log_time` timeline, no `log_tick` (which
        // RERUN_LOG_TICK would switch on).
        rec.set_log_time_enabled(false);
        rec.set_log_tick_enabled(false);
        let mut recorder = Recorder {
            rec,
            file,
            image_every: u64::from(options.image_every.max(1)),
            milestones: Vec::new(),
            taught: None,
            teach_path: Path3::default(),
            replay: ReplayTrack::default(),
            views: MilestoneViews::default(),
            error: None,
            finished: false,
        };
        recorder.log_static_setup();
        let sent = blueprint::send(&recorder.rec);
        recorder.check(sent);
        Ok(recorder)
    }

    fn check(&mut self, result: rerun::RecordingStreamResult<()>) {
        if let Err(e) = result {
            self.keep_error(e.to_string());
        }
    }

    fn keep_error(&mut self, e: String) {
        self.error.get_or_insert(e);
    }

    pub(super) fn log(&mut self, path: &str, what: &impl AsComponents) {
        let r = self.rec.log(path, what);
        self.check(r);
    }

    pub(super) fn log_static(&mut self, path: &str, what: &impl AsComponents) {
        let r = self.rec.log_static(path, what);
        self.check(r);
    }

    pub(super) fn scalar(&mut self, path: &str, value: f64) {
        self.log(path, &rerun::Scalars::single(value));
    }

    /// Two series on one entity (instance 0 and 1).
    pub(super) fn scalar_pair(&mut self, path: &str, values: [f64; 2]) {
        self.log(path, &rerun::Scalars::new(values));
    }

    /// Puts the following logs at this frame of `phase` (and on no other timeline).
    pub(super) fn set_time(&self, phase: Phase, frame: u64, time_s: f64) {
        let (frame_timeline, time_timeline) = phase.timelines();
        self.rec.reset_time();
        self.rec
            .set_time_sequence(frame_timeline, i64::try_from(frame).unwrap_or(i64::MAX));
        self.rec.set_duration_secs(time_timeline, time_s);
    }

    /// Logs a camera image, JPEG-compressed (see [`JPEG_QUALITY`]).
    pub(super) fn log_image(&mut self, path: &str, image: &GrayImage) {
        if let Some(jpeg) = self.encode(image) {
            self.log_jpeg(path, jpeg);
        }
    }

    pub(super) fn log_jpeg(&mut self, path: &str, jpeg: Vec<u8>) {
        self.log(
            path,
            &rerun::EncodedImage::new(jpeg).with_media_type(rerun::MediaType::jpeg()),
        );
    }

    /// The image as a gray JPEG; `None` (and the error kept for `finish`) if it fails.
    pub(super) fn encode(&mut self, image: &GrayImage) -> Option<Vec<u8>> {
        match encode_jpeg(image) {
            Ok(jpeg) => Some(jpeg),
            Err(e) => {
                self.keep_error(e);
                None
            }
        }
    }

    /// Ends the recording: logs the trial's summary, flushes, finishes the file (footer
    /// checked) and renames it into place. Returns the file written, if any.
    pub fn finish(mut self, result: &TrialResult) -> Result<Option<PathBuf>, RecordingError> {
        let m = &result.metrics;
        let [paper_max, paper_final] = result.paper.errors_text();
        let summary = format!(
            "# {}\n\n{}\n\n- outcome: **{}** ({}/{} segments, {} stops)\n- max error {:.3} m, final {:.3} m, {:.0} % of the path within 0.2 m, progress {:.0} %\n- paper: {} (max {}, final {})\n- frames: teach {}, replay {}\n- scene `{}`, camera `{}`, renderer {}\n",
            result.name,
            result.description,
            result.replay.outcome.as_str(),
            result.replay.segments_reached,
            result.replay.segments,
            result.replay.stops,
            m.max_error_m,
            m.final_error_m,
            100.0 * m.share_below_0_2_m,
            100.0 * m.progress,
            result.paper.outcome_text(),
            paper_max,
            paper_final,
            result.teach.frames,
            result.replay.frames,
            result.scene,
            result.camera,
            result.adapter,
        );
        self.log_static("summary", &rerun::TextDocument::from_markdown(summary));
        self.finished = true;
        // Returning early drops `self`, and with it the temporary file.
        if let Some(e) = self.error.take() {
            return Err(RecordingError::Log(e));
        }
        // A viewer that went away must not hang the run.
        self.rec
            .flush_with_timeout(Duration::from_secs(60))
            .map_err(|e| RecordingError::Stream(format!("flushing: {e}")))?;
        // Drops the file sink: its writer thread writes the footer and ends.
        self.rec.finalize_deferred_sinks();
        match self.file.take() {
            Some((path, staged)) => file::finish(path, staged).map(Some),
            None => Ok(None),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        // A trial that failed part-way: its recording is incomplete, so it is not left
        // behind (the stream is dropped with `self`, which ends the writer thread).
        if !self.finished {
            self.rec.finalize_deferred_sinks();
            self.file = None;
        }
    }
}
