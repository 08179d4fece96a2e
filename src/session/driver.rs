//! The one outer frame loop: [`Session::run`] plays frames and hands each finished one to a
//! [`FrameSink`] (PNG frames, replay snapshots, meshes, stats). `render`, `replay`, `export`
//! and the demo are sinks around it; `sim` is one long frame of many steps.
//!
//! Frames are numbered one way everywhere: frame k is the state after k frames, at
//! k × `frame_time_s` of simulated time, after the events scheduled at frame k (so a
//! snapshot at frame k and frame k's picture are the same state); frame 0 is the body as
//! built, after the events at frame 0.

use super::Session;
use crate::output::Progress;

/// What a run of frames writes.
pub trait FrameSink {
    /// Frame `session.frame` is ready (see the module docs for the numbering).
    fn frame(&mut self, session: &mut Session) -> anyhow::Result<()>;

    /// Snapshots named by events at frame `session.frame`, before [`FrameSink::frame`] of the
    /// same state.
    fn snapshot(&mut self, _session: &mut Session, _names: &[String]) -> anyhow::Result<()> {
        Ok(())
    }
}

/// The frames of a run from `first` on, handed to `sink` (`render` and `export`'s
/// `--frames A..B`: frames 0 to B are simulated, A to B written).
pub struct FromFrame<'s, S> {
    first: u64,
    sink: &'s mut S,
}

impl<'s, S: FrameSink> FromFrame<'s, S> {
    pub fn new(first: u64, sink: &'s mut S) -> Self {
        Self { first, sink }
    }
}

impl<S: FrameSink> FrameSink for FromFrame<'_, S> {
    fn frame(&mut self, session: &mut Session) -> anyhow::Result<()> {
        if session.frame < self.first {
            return Ok(());
        }
        self.sink.frame(session)
    }

    fn snapshot(&mut self, session: &mut Session, names: &[String]) -> anyhow::Result<()> {
        if session.frame < self.first {
            return Ok(());
        }
        self.sink.snapshot(session, names)
    }
}

/// How a run of frames ended.
#[derive(Clone, Debug, Default)]
pub struct RunEnd {
    /// The last frame handed to the sink.
    pub last_frame: u64,
    /// Why the blow-up guard stopped the run before its end, when it did: the sink has every
    /// frame up to the last good one.
    pub halted: Option<String>,
}

impl Session {
    /// Plays `frames` frames from the current one and hands frames `self.frame` to
    /// `self.frame + frames` (both included) to `sink`; `what` names the progress shown. A
    /// run the blow-up guard stops ends early with [`RunEnd::halted`]; any other error, a
    /// signal to stop among them, is returned.
    pub fn run(
        &mut self,
        frames: u64,
        sink: &mut dyn FrameSink,
        what: &str,
    ) -> anyhow::Result<RunEnd> {
        let last = self.frame.saturating_add(frames);
        let mut progress = Progress::new(what, frames);
        loop {
            crate::output::interrupted()?;
            let at_end = self.frame == last;
            // The events at the last frame come with no step after them.
            if at_end {
                self.end_frames()?;
            } else {
                self.begin_frame()?;
            }
            if !self.snapshots.is_empty() {
                let names = self.snapshots.clone();
                sink.snapshot(self, &names)?;
            }
            sink.frame(self)?;
            if at_end {
                return Ok(RunEnd {
                    last_frame: self.frame,
                    halted: None,
                });
            }
            if let Err(e) = self.advance(None) {
                return match self.sim.halted() {
                    Some(_) => Ok(RunEnd {
                        last_frame: self.frame,
                        halted: Some(format!("{e:#}")),
                    }),
                    None => Err(e),
                };
            }
            progress.inc(1);
        }
    }
}
