//! `springbead view`: the window.

use std::path::PathBuf;

use anyhow::bail;
use clap::Args;

use super::{BACKEND_HELP, SolverArgs, check_ranges};
use crate::session::{Backend, Replay, Setup};
use crate::viewer::app::ViewOptions;

#[derive(Args)]
pub(super) struct ViewArgs {
    /// A built-in scene name (see `springbead scenes`) or a scene file (.toml); default:
    /// bunny.
    #[arg(long, conflicts_with = "replay")]
    scene: Option<String>,
    /// Beads to fill the bodies with (with --replay: instead of the replay's).
    #[arg(long, allow_negative_numbers = true)]
    beads: Option<u32>,
    /// Connections per bead, for every material (with --replay: instead of the replay's).
    #[arg(long, allow_negative_numbers = true)]
    connections: Option<u32>,
    /// Seed of the builder's random choices (with --replay: instead of the replay's).
    #[arg(long, allow_negative_numbers = true)]
    seed: Option<u64>,
    #[command(flatten)]
    solver: SolverArgs,
    /// Where the model runs (default: auto; with --replay, the replay's `backend`).
    #[arg(long, value_enum, long_help = BACKEND_HELP)]
    backend: Option<Backend>,
    /// Play this replay file in the window; --beads, --connections, --seed, --integrator,
    /// --dt and --backend override the file's.
    #[arg(long)]
    replay: Option<PathBuf>,
    /// Draw this many frames, each simulating one whole frame, then exit 0.
    #[arg(long, allow_negative_numbers = true)]
    exit_after_frames: Option<u64>,
    /// With --exit-after-frames: save the last frame of the window here (PNG).
    #[arg(long, requires = "exit_after_frames")]
    screenshot: Option<PathBuf>,
    /// Window width, pixels.
    #[arg(long, allow_negative_numbers = true, default_value_t = 1280)]
    width: u32,
    /// Window height, pixels.
    #[arg(long, allow_negative_numbers = true, default_value_t = 720)]
    height: u32,
    /// Draw at full quality always (without it the live viewer draws the slices smaller
    /// and fewer to hold the panel's frame-time target, 33 ms by default).
    #[arg(long)]
    fixed_quality: bool,
}

pub(super) fn run(args: &ViewArgs) -> anyhow::Result<()> {
    open(args.options()?)
}

impl ViewArgs {
    /// What the window is to show: the scene with the overrides, or the replay with them.
    fn options(&self) -> anyhow::Result<ViewOptions> {
        if self.exit_after_frames == Some(0) {
            bail!("--exit-after-frames 0: out of range (allowed: 1 or more)");
        }
        // The replay's setup or the scene's, then the overrides onto it (the scene checked
        // before the window opens is the one played).
        let mut replay = self.replay.as_deref().map(Replay::from_file).transpose()?;
        let mut setup = match &replay {
            Some(r) => r.setup.clone(),
            None => Setup {
                backend: Backend::Auto,
                ..Setup::for_scene(self.scene.as_deref().unwrap_or("bunny"))
            },
        };
        setup.backend = self.backend.unwrap_or(setup.backend);
        setup.beads = self.beads.or(setup.beads);
        setup.connections = self.connections.or(setup.connections);
        setup.seed = self.seed.or(setup.seed);
        self.solver.apply_to_setup(&mut setup)?;
        if let Some(r) = &mut replay {
            r.setup = setup.clone();
        }
        let base = replay.as_ref().and_then(|r| r.base_dir.clone());
        Ok(ViewOptions {
            setup,
            base,
            replay,
            exit_after_frames: self.exit_after_frames.unwrap_or(0),
            screenshot: self.screenshot.clone(),
            size: (self.width, self.height),
            adaptive_quality: !self.fixed_quality,
            script: None,
        })
    }
}

/// Checks the window's size and the scene before a window opens, then runs the viewer.
pub(super) fn open(opts: ViewOptions) -> anyhow::Result<()> {
    open_report(opts).map(|_| ())
}

/// [`open`], with what the run recorded.
pub(super) fn open_report(opts: ViewOptions) -> anyhow::Result<crate::viewer::app::RunReport> {
    check_ranges(&[
        ("--width", opts.size.0, 64, 8192),
        ("--height", opts.size.1, 64, 8192),
    ])?;
    opts.setup.load_scene(opts.base.as_deref())?;
    crate::viewer::app::run(opts)
}

#[cfg(test)]
mod tests {
    use clap::Parser as _;

    use super::super::{Cli, Command};

    fn view_args(args: &[&str]) -> super::ViewArgs {
        let cli = Cli::try_parse_from(["springbead", "view"].iter().chain(args)).expect("parses");
        match cli.command {
            Some(Command::View(v)) => v,
            _ => panic!("not view"),
        }
    }

    #[test]
    fn a_replay_takes_the_body_and_solver_overrides() {
        let demo = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/demos/egg_drop.toml");
        let args = view_args(&[
            "--replay",
            demo,
            "--beads",
            "2000",
            "--connections",
            "7",
            "--seed",
            "9",
            "--integrator",
            "rk4",
            "--dt",
            "1e-4",
            "--backend",
            "cpu",
        ]);
        let opts = args.options().expect("options");
        let replay = opts.replay.as_ref().expect("the replay");
        for setup in [&replay.setup, &opts.setup] {
            assert_eq!(setup.beads, Some(2000));
            assert_eq!(setup.connections, Some(7));
            assert_eq!(setup.seed, Some(9));
            assert_eq!(setup.integrator, Some(crate::sim::IntegratorKind::Rk4));
            assert_eq!(setup.params.dt_s, Some(1e-4));
            assert_eq!(setup.backend, crate::session::Backend::Cpu);
        }
        // The scene the window would build: the replay's, with 2,000 beads.
        let scene = opts
            .setup
            .load_scene(opts.base.as_deref())
            .expect("the scene");
        assert_eq!(scene.beads, 2000);
        assert_eq!(scene.solver.integrator, crate::sim::IntegratorKind::Rk4);
        // Without overrides the replay's own, and its backend.
        let plain = view_args(&["--replay", demo]).options().expect("options");
        let r = plain.replay.as_ref().expect("the replay");
        assert_eq!(plain.setup, r.setup);
        assert_eq!(
            plain
                .setup
                .load_scene(plain.base.as_deref())
                .expect("scene")
                .beads,
            crate::session::Replay::from_file(std::path::Path::new(demo))
                .expect("replay")
                .setup
                .load_scene(r.base_dir.as_deref())
                .expect("scene")
                .beads
        );
        // A scene and a replay: one or the other.
        assert!(
            Cli::try_parse_from(["springbead", "view", "--replay", demo, "--scene", "egg"])
                .is_err()
        );
        // Out of range overrides are refused before a window.
        assert!(
            view_args(&["--replay", demo, "--dt", "5"])
                .options()
                .is_err()
        );
    }
}
