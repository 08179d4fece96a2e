//! The live viewer's simulation thread. It steps the shared session as fast as real time
//! allows, never ahead of it, and hands each finished frame to the window's thread as a
//! [`Snapshot`]; the window draws the newest one and sends inputs through the session
//! (which stamps them with the frame they apply at, as a recording needs).
//!
//! The thread holds the session for at most [`HOLD`] at a time and gives it up fairly, so
//! a panel or a mouse move waits at most that long. It runs at the window's priority, in a
//! pool of all cores but one beside a hardware GPU and of half of them beside a software
//! one ([`software_gpu_threads`]): the pacer keeps its demand to what real time needs, and
//! the viewer starts at a bead count whose steps fit in that
//! ([`super::resolution`]). Below the window's priority (nice 10, as it once ran), a
//! software GPU's threads took its core: on a 2-core EPYC the bunny at 3000 beads ran at
//! ×0.65 of real time at nice 10 and ×0.97 at nice 0, drawing 28.5 fps either way.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use parking_lot::{Mutex, MutexGuard};

use crate::session::{Session, Snapshot};

/// The session that the window's thread and the simulation thread share.
pub type SharedSession = Arc<Mutex<Session>>;

/// Most wall time the simulation thread holds the session at once.
pub const HOLD: Duration = Duration::from_millis(4);
/// Longest sleep between looks at the controls (held, stopped, stepped once).
const NAP: Duration = Duration::from_millis(10);

/// The cores this process may use.
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, std::num::NonZero::get)
}

/// Worker threads the simulation uses beside a window on a hardware GPU: all cores but
/// one, at least one.
pub fn default_threads() -> usize {
    cores().saturating_sub(1).max(1)
}

/// Worker threads the simulation uses beside a software GPU, which rasterizes on the same
/// cores (lavapipe, a thread per core): half the cores, at least one. The rasterizer takes
/// what the paced simulation leaves; with it held to one thread (`LP_NUM_THREADS=1`) the
/// picture fell from 28.7 to 21 fps at the same real time (2-core EPYC, 3000 beads).
pub fn software_gpu_threads(cores: usize) -> usize {
    (cores / 2).max(1)
}

#[derive(Default)]
struct Control {
    stop: AtomicBool,
    held: AtomicBool,
    step_once: AtomicBool,
}

#[derive(Default)]
struct Outbox {
    latest: Option<Snapshot>,
    error: Option<String>,
}

/// When the next frame may begin: frame `f` not before `origin + (f - origin frame)`
/// frames of wall time, so the simulated clock never runs ahead of the wall clock. A
/// simulation that falls behind starts the count again rather than racing to catch up.
#[derive(Clone, Copy, Debug, Default)]
pub struct Pacer {
    origin: Option<(Instant, u64)>,
}

impl Pacer {
    /// How long to wait before frame `frame` begins, for frames of `frame_s` simulated
    /// seconds.
    pub fn wait_before(&mut self, frame: u64, frame_s: f64, now: Instant) -> Duration {
        let Some((t0, f0)) = self.origin.filter(|o| o.1 <= frame) else {
            self.origin = Some((now, frame));
            return Duration::ZERO;
        };
        let due = t0 + Duration::from_secs_f64((frame - f0) as f64 * frame_s.max(0.0));
        if let Some(wait) = due.checked_duration_since(now) {
            return wait;
        }
        if now.duration_since(due).as_secs_f64() > frame_s {
            self.origin = Some((now, frame));
        }
        Duration::ZERO
    }

    /// Forgets the count (after a hold): the next frame begins at once.
    pub fn reset(&mut self) {
        self.origin = None;
    }
}

/// The running simulation thread; dropping it stops and joins it.
pub struct SimThread {
    control: Arc<Control>,
    outbox: Arc<Mutex<Outbox>>,
    handle: Option<JoinHandle<()>>,
}

impl SimThread {
    /// Starts stepping `shared` on a new thread with `threads` workers; `held` says
    /// whether it starts held.
    pub fn start(shared: SharedSession, threads: usize, held: bool) -> anyhow::Result<Self> {
        let control = Arc::new(Control::default());
        control.held.store(held, Ordering::Relaxed);
        let outbox = Arc::new(Mutex::new(Outbox::default()));
        let (c, o) = (control.clone(), outbox.clone());
        let handle = std::thread::Builder::new()
            .name("springbead-sim".into())
            .spawn(move || run(&shared, &c, &o, threads))
            .map_err(|e| anyhow::anyhow!("cannot start the simulation thread: {e}"))?;
        Ok(Self {
            control,
            outbox,
            handle: Some(handle),
        })
    }

    /// Held: no new frame begins (the one under way finishes).
    pub fn set_held(&self, held: bool) {
        self.control.held.store(held, Ordering::Relaxed);
        self.wake();
    }

    /// While held, simulate one more frame.
    pub fn step_once(&self) {
        self.control.step_once.store(true, Ordering::Relaxed);
        self.wake();
    }

    /// The newest frame finished since the last call, if any (frames finished in between
    /// are skipped: the window draws the newest).
    pub fn take_latest(&self) -> Option<Snapshot> {
        self.outbox.lock().latest.take()
    }

    /// The error that stopped the simulation (a blow-up it could not recover from); the
    /// thread holds itself until [`SimThread::set_held`] lets it go again.
    pub fn take_error(&self) -> Option<String> {
        self.outbox.lock().error.take()
    }

    fn wake(&self) {
        if let Some(h) = &self.handle {
            h.thread().unpark();
        }
    }
}

impl Drop for SimThread {
    fn drop(&mut self) {
        self.control.stop.store(true, Ordering::Relaxed);
        self.wake();
        if let Some(h) = self.handle.take()
            && h.join().is_err()
        {
            log::error!("the simulation thread panicked");
        }
    }
}

fn run(shared: &SharedSession, control: &Control, outbox: &Mutex<Outbox>, threads: usize) {
    let work = || steps(shared, control, outbox);
    match rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .thread_name(|i| format!("springbead-sim-{i}"))
        .build()
    {
        Ok(pool) => pool.install(work),
        Err(e) => {
            log::warn!("the simulation runs in the shared thread pool: {e}");
            work();
        }
    }
}

fn steps(shared: &SharedSession, control: &Control, outbox: &Mutex<Outbox>) {
    let mut pacer = Pacer::default();
    // The last frame failed: nothing more until the person lets it go (resume or step).
    let mut failed = false;
    while !control.stop.load(Ordering::Relaxed) {
        if failed {
            if control.held.load(Ordering::Relaxed) && !control.step_once.load(Ordering::Relaxed) {
                std::thread::park_timeout(NAP);
                continue;
            }
            failed = false;
            control.step_once.store(false, Ordering::Relaxed);
        }
        let mut s = shared.lock();
        if !s.frame_open() {
            let held = control.held.load(Ordering::Relaxed);
            if held && !control.step_once.load(Ordering::Relaxed) {
                drop(s);
                pacer.reset();
                std::thread::park_timeout(NAP);
                continue;
            }
            let frame_s = f64::from(s.setup.frame_time_s);
            let wait = pacer.wait_before(s.frame, frame_s, Instant::now());
            if !wait.is_zero() {
                drop(s);
                std::thread::park_timeout(wait.min(NAP));
                continue;
            }
            if held {
                control.step_once.store(false, Ordering::Relaxed);
            }
        }
        match s.advance(Some(HOLD)) {
            Ok(true) => {
                let mut snap = s.snapshot();
                MutexGuard::unlock_fair(s);
                // The picture's volume and normals are made here, off the drawing thread.
                snap.make_volume();
                outbox.lock().latest = Some(snap);
                continue;
            }
            Ok(false) => {}
            Err(e) => {
                failed = true;
                control.held.store(true, Ordering::Relaxed);
                outbox.lock().error = Some(format!("{e:#}"));
            }
        }
        MutexGuard::unlock_fair(s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pacer_never_lets_a_frame_begin_before_its_time_and_does_not_race_to_catch_up() {
        let t0 = Instant::now();
        let mut p = Pacer::default();
        let ms = |x: u64| Duration::from_millis(x);
        assert_eq!(p.wait_before(5, 0.1, t0), Duration::ZERO);
        assert_eq!(p.wait_before(6, 0.1, t0 + ms(30)), ms(70));
        assert_eq!(p.wait_before(6, 0.1, t0 + ms(100)), Duration::ZERO);
        // Behind by more than a frame: frame 8 at 500 ms starts the count again there.
        assert_eq!(p.wait_before(8, 0.1, t0 + ms(500)), Duration::ZERO);
        assert_eq!(p.wait_before(9, 0.1, t0 + ms(520)), ms(80));
        // A frame number that went back (a rebuild) starts again too.
        assert_eq!(p.wait_before(0, 0.1, t0 + ms(530)), Duration::ZERO);
        assert_eq!(p.wait_before(1, 0.1, t0 + ms(530)), ms(100));
    }
}
