//! `springbead sim`: a body simulated for a number of steps, and its summary.

use anyhow::bail;
use clap::Args;

use super::{BACKEND_HELP, BodyArgs, check_sphere_push, load_scene};
use crate::body;
use crate::scene::Scene;
use crate::session::{Backend, Session, Setup, gpu_for, push_velocity};
use crate::sim::{IntegratorKind, Simulation, Summary};

#[derive(Args)]
pub(super) struct SimArgs {
    #[command(flatten)]
    body: BodyArgs,
    /// Steps to simulate.
    #[arg(long, allow_negative_numbers = true)]
    steps: u64,
    /// explicit-euler (the paper's), symplectic-euler, velocity-verlet, rk4,
    /// implicit-euler or xpbd; default: the scene's.
    #[arg(long)]
    integrator: Option<IntegratorKind>,
    /// Time step in seconds; default: the scene's.
    #[arg(long, allow_negative_numbers = true)]
    dt: Option<f32>,
    #[arg(long, value_enum, default_value_t = Backend::Cpu, help = BACKEND_HELP)]
    backend: Backend,
    /// Drive the scene's sphere at this speed (m/s) towards the body's centre.
    #[arg(long, allow_negative_numbers = true)]
    sphere_push: Option<f32>,
    /// Melting: the probability per second that an alive spring is cut.
    #[arg(long, allow_negative_numbers = true)]
    melt_rate: Option<f32>,
    /// Pick the cheapest integrator and time step whose positions stay within this relative
    /// error (RMS over the body size) of a reference run on this scene.
    #[arg(long, allow_negative_numbers = true)]
    tolerance: Option<f32>,
    /// Print the summary as one JSON line.
    #[arg(long)]
    json: bool,
}

/// What to simulate on a scene, besides the scene: the command's options.
#[derive(Clone, Debug)]
pub(super) struct SimJob {
    pub steps: u64,
    pub integrator: Option<IntegratorKind>,
    pub dt: Option<f32>,
    pub backend: Backend,
    pub sphere_push: Option<f32>,
    pub melt_rate: Option<f32>,
    pub tolerance: Option<f32>,
}

impl SimJob {
    /// `steps` steps with the scene's integrator, time step and tolerance, on the CPU.
    pub fn steps(steps: u64) -> Self {
        Self {
            steps,
            integrator: None,
            dt: None,
            backend: Backend::Cpu,
            sphere_push: None,
            melt_rate: None,
            tolerance: None,
        }
    }
}

pub(super) fn run(args: &SimArgs) -> anyhow::Result<()> {
    let job = SimJob {
        steps: args.steps,
        integrator: args.integrator,
        dt: args.dt,
        backend: args.backend,
        sphere_push: args.sphere_push,
        melt_rate: args.melt_rate,
        tolerance: args.tolerance,
    };
    let summary = simulate(load_scene(&args.body)?, &job)?;
    print_summary(&summary, args.json)
}

/// Prints the summary (one JSON line, or pretty); a run the guard stopped is an error.
pub(super) fn print_summary(summary: &Summary, json: bool) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string(summary)?);
    } else {
        println!("{}", serde_json::to_string_pretty(summary)?);
    }
    match &summary.halted {
        Some(why) => bail!("{why}"),
        None => Ok(()),
    }
}

/// Simulates `job` on `scene` and returns the summary: a session without a picture, whose
/// one frame is the job's steps.
pub(super) fn simulate(mut scene: Scene, job: &SimJob) -> anyhow::Result<Summary> {
    if let Some(dt) = job.dt {
        super::check_dt(dt)?;
        // The given step, not an automatic one (which some bodies cannot have).
        scene.solver.dt_s = Some(dt);
    }
    if let Some(rate) = job.melt_rate
        && !(rate.is_finite() && (0.0..=1e3).contains(&rate))
    {
        bail!("--melt-rate {rate}: out of range (allowed: 0 to 1000 per s)");
    }
    if let Some(speed) = job.sphere_push {
        check_sphere_push(speed)?;
    }
    if let Some(k) = job.integrator {
        // Before the build: the automatic step is the integrator's.
        scene.solver.integrator = k;
    }
    let setup = Setup::for_scene(&scene.name);
    let mut session = Session::with_scene(&setup, None, scene, None)?;
    let sim = &mut session.sim;
    let mut params = sim.params;
    if let Some(dt) = job.dt {
        params.dt_s = dt;
        if let Some(c) = &mut sim.dt_choice {
            c.dt_s = dt;
            c.source = "command line";
        }
    }
    if let Some(rate) = job.melt_rate {
        params.melt_rate_per_s = rate;
    }
    if let Some(speed) = job.sphere_push {
        let Some(sphere) = params.sphere.as_mut() else {
            bail!(
                "--sphere-push: scene `{}` has no sphere",
                session.scene.name
            );
        };
        sphere.velocity_m_per_s = push_velocity(sphere.center_m, &sim.state.pos, speed);
    }
    sim.set_params(params)?;
    sim.keep_params_on_reset();
    if let Some(tol) = job.tolerance.or(session.scene.solver.tolerance) {
        let safety = session.scene.solver.dt_safety;
        choose_for_tolerance(&mut session.sim, &session.body, tol, safety)?;
    }
    let sim = &session.sim;
    log::info!(
        "{}: dt = {:e} s ({}), predicted critical dt {}",
        sim.integrator(),
        sim.params.dt_s,
        sim.dt_choice.map_or("given", |c| c.source),
        sim.dt_choice
            .and_then(|c| c.critical_dt_s)
            .map_or("none (unconditionally stable)".to_string(), |c| format!(
                "{c:e} s"
            ))
    );
    if let Some(ctx) = gpu_for(job.backend)? {
        session.attach_gpu(ctx)?;
    }
    session.show_step_progress("sim: steps", job.steps);
    // The steps run as one frame; the frame ends with them, or where the guard gave up.
    if let Err(e) = session.step_frame_of(job.steps)
        && session.sim.halted().is_none()
    {
        return Err(e);
    }
    Ok(session.summary())
}

/// `--tolerance`: the cheapest integrator and time step within `tol` of a reference run.
fn choose_for_tolerance(
    sim: &mut Simulation,
    built: &body::Body,
    tol: f32,
    safety: f32,
) -> anyhow::Result<()> {
    if !(tol.is_finite() && (1e-6..=1.0).contains(&tol)) {
        bail!("--tolerance {tol}: out of range (allowed: 1e-6 to 1)");
    }
    let Some((kind, dt, error, cost)) =
        crate::bench::accuracy::choose_for_tolerance(built, sim.params, tol as f64, safety)
    else {
        bail!("--tolerance {tol}: no integrator and time step tried on this scene meets it");
    };
    log::info!(
        "tolerance {tol}: chose {kind} at dt = {dt:e} s (measured error {error:.2e}, {cost:.0} ms per simulated s)"
    );
    let mut p = sim.params;
    p.dt_s = dt as f32;
    sim.set_integrator(kind);
    sim.set_params(p)?;
    let bound = sim.stability_bound(crate::sim::stability::AUTO_DT_ITERATIONS);
    if let Some(c) = &mut sim.dt_choice {
        c.dt_s = dt as f32;
        c.source = "tolerance";
        c.critical_dt_s = bound.critical_dt(kind);
    }
    Ok(())
}
