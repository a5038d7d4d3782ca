//! One trial: a short sequence of stages on the trial's own actor system — ground truth →
//! capture → register → search loop (propose → palpate → observe)* → estimate → reconstruct →
//! evaluate → the sampler's model — each recording what it produced as typed [`Record`]s.
//!
//! Threads: the driver (this module) runs on the trial's actix system; the recorder and the
//! search stage (the sampler) each run on an arbiter of their own, and the control loop on its
//! own fixed-step thread. After a palpation the driver hands its records to the recorder and
//! its observation to the sampler at once, so writing the palpation's files (and the per-tick
//! MCAP messages) overlaps the sampler's refit; the order of everything recorded is the
//! mailbox order, so a run is the same whatever the threads do.

use std::path::Path;
use std::sync::Arc;

use actix::prelude::*;
use seebelow_geometry::eval::{EvalParams, Evaluation, PointSource, Scores, evaluate};
use seebelow_sdk::*;

use crate::actors::*;
use crate::calibration::Calibration;
use crate::config::Experiment;
use crate::control::{self, ControlLoop, PalpationReport, PalpationRequest};
use crate::error::RuntimeError;
use crate::experiment::{Progress, ProgressFn, TrialSummary};
use crate::locate::{Hit, Location, locate, located_tumor};
use crate::plugin::*;
use crate::recorder::{Cloud, Record, Recorder, Surface};
use crate::records::{self, Event, Status, TrialRecord};
use crate::resolve::{Plugins, Resolved, check_grid, config_or_call, create_plugins};
use crate::rundir::write;
use crate::safety::{SafetyStage, Workspace};
use crate::seeds::trial_seed;
use crate::sensing::Sensing;
use crate::validate::{Invalid, Validate, ceiling, count_up_to, positive_up_to};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Runs one trial into `dir` on its own actor system.
pub fn run_trial(
    exp: &Experiment,
    resolved: &Resolved,
    trial: u32,
    dir: &Path,
    progress: Option<ProgressFn>,
) -> Result<TrialSummary, RuntimeError> {
    let seed = trial_seed(exp.experiment.seed, trial);
    let system = System::new();
    system.block_on(async {
        let recorder = Recorder::with_options(dir, &exp.recorder)?;
        let recorder_thread = Arbiter::new();
        let recorder = Recorder::start_in_arbiter(&recorder_thread.handle(), |_| recorder);
        // From the start, the directory says the trial is under way (replaced when it ends).
        let running = TrialRecord::running(trial, seed);
        write(&dir.join("summary.json"), &records::json_file(&running))?;
        let mut driver = Trial {
            exp,
            recorder: recorder.clone(),
            summary: TrialSummary::new(trial, seed, dir),
            progress,
        };
        let result = driver.run(resolved).await.map(|()| driver.summary);
        let summary = Record::Summary(Box::new(summary_record(trial, seed, &result)));
        let flushed = recorder.send(summary).await;
        drop(recorder);
        recorder_thread.stop();
        let _ = recorder_thread.join();
        let result = result?;
        flushed.map_err(|e| RuntimeError::Internal(format!("recorder: {e}")))??;
        Ok(result)
    })
}

/// `summary.json` for a trial's result.
fn summary_record(
    trial: u32,
    seed: u64,
    result: &Result<TrialSummary, RuntimeError>,
) -> TrialRecord {
    let mut record = TrialRecord::running(trial, seed);
    match result {
        Ok(s) => {
            record.status = Status::Ok;
            record.counts = Some(s.counts.clone());
            record.evaluation = s.evaluation.clone();
            record.evaluation_tip = s.evaluation_tip.clone();
            record.sampler_model = s.sampler_model.clone();
            record.tumor = s.tumor.clone();
        }
        Err(e) => {
            record.status = match e {
                RuntimeError::Interrupted { .. } => Status::Interrupted,
                _ => Status::Failed,
            };
            record.error = Some(e.to_string());
        }
    }
    record
}

async fn ask<A, M, T>(addr: &Addr<A>, msg: M) -> Result<T, RuntimeError>
where
    A: Actor<Context = actix::Context<A>> + Handler<M>,
    M: Message<Result = Result<T, RuntimeError>> + Send + 'static,
    T: Send + 'static,
{
    answer(addr.send(msg).await)
}

/// An actor's answer, a closed mailbox as an internal error.
fn answer<T>(r: Result<Result<T, RuntimeError>, MailboxError>) -> Result<T, RuntimeError> {
    r.map_err(|e| RuntimeError::Internal(format!("actor mailbox: {e}")))?
}

/// The control thread and the actor in front of it.
struct Control {
    addr: Addr<ControlActor>,
    handle: std::thread::JoinHandle<()>,
}

impl Control {
    /// Ends the control thread (before the plugins it drives go away).
    async fn stop(self) {
        let _ = self.addr.send(Shutdown).await;
        let _ = self.handle.join();
    }
}

/// The search stage on its own arbiter.
struct Search {
    addr: Addr<SearchActor>,
    thread: Arbiter,
}

impl Search {
    /// Ends the search stage and drops the sampler (before the world goes away).
    fn stop(self) {
        drop(self.addr);
        self.thread.stop();
        let _ = self.thread.join();
    }
}

/// The driver of one trial.
struct Trial<'a> {
    exp: &'a Experiment,
    recorder: Addr<Recorder>,
    summary: TrialSummary,
    progress: Option<ProgressFn>,
}

impl Trial<'_> {
    async fn record(&self, record: Record) -> Result<(), RuntimeError> {
        ask(&self.recorder, record).await
    }

    async fn event(&self, event: Event) -> Result<(), RuntimeError> {
        self.record(Record::Event(event)).await
    }

    /// The stages, in order; the control thread and the sampler stop before the plugins do.
    async fn run(&mut self, resolved: &Resolved) -> Result<(), RuntimeError> {
        let s = &self.summary;
        let mut plugins = create_plugins(self.exp, resolved, s.trial, s.seed, &s.dir)?;
        let ground_truth = self.ground_truth(&mut plugins).await?;
        let Plugins {
            world,
            scene,
            sensor,
            robot,
            registration,
            sampler,
            strategy,
            reconstructor,
        } = plugins;
        let cloud = self.capture(scene).await?;
        let grid = self.register(registration, cloud).await?;
        let control = self.start_control(robot, sensor, strategy, &grid)?;
        let search = SearchActor {
            sampler,
            grid: grid.clone(),
            history: Vec::new(),
        };
        let thread = Arbiter::new();
        let search = Search {
            addr: SearchActor::start_in_arbiter(&thread.handle(), |_| search),
            thread,
        };
        let result = async {
            let (tips, hits) = self.search_loop(&search.addr, &control.addr, &grid).await?;
            self.estimate(&search.addr).await?;
            let located = self.locate(&hits, &grid).await?;
            let rec = ReconstructionActor(reconstructor).start();
            let mesh = self
                .reconstruct(&rec, &located.points, &grid, false)
                .await?;
            self.summary.tumor = located_tumor(&located, &mesh, &grid);
            if let Some(gt) = &ground_truth {
                self.summary.evaluation = Some(self.evaluate(&mesh, gt, false).await?);
            }
            let tip_mesh = self.reconstruct(&rec, &tips, &grid, true).await?;
            if let Some(gt) = &ground_truth {
                self.summary.evaluation_tip = Some(self.evaluate(&tip_mesh, gt, true).await?);
            }
            // Last: the reconstruction is on disk whatever `model` does.
            self.sampler_model(&search.addr).await?;
            Ok(())
        }
        .await;
        control.stop().await;
        search.stop();
        drop(world);
        result
    }

    /// The world's true tumor surface, when it has one (recorded).
    async fn ground_truth(&self, plugins: &mut Plugins) -> Result<Option<Mesh>, RuntimeError> {
        let truth = match plugins.world.as_mut() {
            Some(world) => world.ground_truth()?,
            None => None,
        };
        if let Some(mesh) = &truth {
            let surface = Surface::GroundTruth;
            let mesh = mesh.clone();
            self.record(Record::Mesh { surface, mesh }).await?;
        }
        // A world with no tumor (healthy tissue, a calibration reference) has nothing to score
        // against: no evaluation, whatever was located.
        Ok(truth.filter(|m| !m.vertices.is_empty()))
    }

    /// The trial's `[calibration]`.
    fn calibration(&self) -> Result<Calibration, RuntimeError> {
        Calibration::of(self.exp)
    }

    /// Capture: one scan of the scene.
    async fn capture(&self, scene: SceneHandle) -> Result<Vec<Vec3>, RuntimeError> {
        let sensing = SensingActor(scene, self.calibration()?).start();
        let points = ask(&sensing, Capture).await?;
        let n = points.len();
        self.event(Event::Capture { points: n }).await?;
        let cloud = Cloud::Scan;
        self.record(Record::Points {
            cloud,
            points: points.clone(),
        })
        .await?;
        Ok(points)
    }

    /// Register: the scan becomes the surface grid.
    async fn register(
        &self,
        registration: RegistrationHandle,
        cloud: Vec<Vec3>,
    ) -> Result<Arc<Grid>, RuntimeError> {
        let reg = RegistrationActor(registration).start();
        // A registration config error (an ROI off the scan) is located as `check` locates it.
        let registered = ask(&reg, Register(cloud)).await.map_err(|e| match e {
            RuntimeError::Call(c) => config_or_call(self.exp, c),
            e => e,
        })?;
        let grid = Arc::new(registered.grid);
        let valid_cells = check_grid(self.exp, &grid)?;
        let cells = grid.cells.len();
        self.event(Event::Register { cells, valid_cells }).await?;
        self.record(Record::Grid((*grid).clone())).await?;
        for (surface, mesh) in [
            (Surface::SurfaceMesh, registered.surface_mesh),
            (Surface::RoiMesh, registered.roi_mesh),
        ] {
            self.record(Record::Mesh { surface, mesh }).await?;
        }
        Ok(grid)
    }

    /// Starts the fixed-step control loop on its own thread.
    fn start_control(
        &self,
        robot: RobotHandle,
        sensor: ForceSensorHandle,
        strategy: StrategyHandle,
        grid: &Grid,
    ) -> Result<Control, RuntimeError> {
        let exp = self.exp;
        // Validated when the config was loaded.
        let calibration = self.calibration()?;
        let sensing = Sensing::new(&exp.sensing, calibration)
            .map_err(|e| RuntimeError::Internal(e.to_string()))?;
        let dt = 1.0 / exp.control.rate_hz;
        let clock = crate::clock::for_mode(exp.experiment.clock, dt);
        let workspace = Workspace::around_grid(
            &grid.view(),
            exp.safety.workspace_margin_m,
            exp.safety.retract_distance_m * 2.0,
        );
        // Validated when the config was loaded; checked again where the limits take effect.
        let safety = SafetyStage::new(exp.safety.clone(), workspace)
            .map_err(|e| RuntimeError::Internal(format!("[safety] {}: {}", e.key, e.message)))?
            .with_surface(grid.clone());
        let control = ControlLoop {
            robot,
            sensor,
            strategy,
            clock,
            safety,
            sensing,
            calibration,
            max_palpation_s: exp.control.max_palpation_s,
            max_retract_s: 2.0,
            record_ticks: exp.recorder.mcap,
            samples: Vec::new(),
            lost_samples: 0,
        };
        let name = format!("control-{}", self.summary.trial);
        let control::ControlThread { jobs, handle } = control::spawn(control, name)?;
        let addr = ControlActor { jobs: Some(jobs) }.start();
        Ok(Control { addr, handle })
    }

    /// The search loop: until the budget is spent or the sampler has no cell left; returns the
    /// hits' tip-centre points and every palpation as the locator takes it.
    async fn search_loop(
        &mut self,
        search: &Addr<SearchActor>,
        control: &Addr<ControlActor>,
        grid: &Grid,
    ) -> Result<(Vec<Vec3>, Vec<Hit>), RuntimeError> {
        let budget = self.exp.experiment.palpations;
        let mut points = Vec::new();
        let mut hits = Vec::new();
        let mut aborts_in_a_row = 0u32;
        for palpation in 0..budget {
            if crate::interrupt::level() >= crate::interrupt::FINISH {
                self.event(Event::Interrupted { palpation }).await?;
                return Err(RuntimeError::Interrupted { palpation });
            }
            let Proposal::Cell(cell) = ask(search, Propose).await? else {
                self.event(Event::Exhausted { palpation }).await?;
                break;
            };
            let (target, report) = self.palpate(control, grid, palpation, cell).await?;
            self.count(&report, &mut points);
            // Every palpation goes to the locator: the misses tell it how deep healthy tissue is.
            hits.push(Hit::of(palpation, &target, &report, &self.exp.location));
            let abort = report.abort_reason(self.exp.control.max_palpation_s);
            aborts_in_a_row = if abort.is_some() {
                aborts_in_a_row + 1
            } else {
                0
            };
            self.observe(search, palpation, target, report, (abort, aborts_in_a_row))
                .await?;
            if let Some(p) = &self.progress {
                p(&Progress {
                    trial: self.summary.trial,
                    palpations: palpation + 1,
                    budget,
                });
            }
        }
        Ok((points, hits))
    }

    /// Propose and palpate: one palpation of `cell` on the control thread.
    async fn palpate(
        &self,
        control: &Addr<ControlActor>,
        grid: &Grid,
        number: u32,
        cell_index: u32,
    ) -> Result<(GridCell, PalpationReport), RuntimeError> {
        let cell = *grid.cells.get(cell_index as usize).ok_or_else(|| {
            RuntimeError::Internal(format!("proposed cell {cell_index} is not in the grid"))
        })?;
        let (palpation, u, v) = (number, cell.u, cell.v);
        self.event(Event::Propose {
            palpation,
            cell: cell_index,
            u,
            v,
        })
        .await?;
        let request = PalpationRequest {
            number,
            cell_index,
            cell,
        };
        let report = ask(control, Palpate(request)).await?;
        let obs = &report.observation;
        self.event(Event::Palpate {
            palpation,
            cell: cell_index,
            stiffness_n_per_m: obs.stiffness,
            hit: obs.hit,
            ticks: report.ticks,
            waypoints: report.waypoints.len(),
            aborted: report.aborted,
        })
        .await?;
        Ok((cell, report))
    }

    /// Adds a palpation to the trial's counts, and its points to the reconstruction's input.
    fn count(&mut self, report: &PalpationReport, points: &mut Vec<Vec3>) {
        let obs = &report.observation;
        let c = &mut self.summary.counts;
        c.palpations += 1;
        c.hits += u32::from(obs.hit != 0);
        c.ticks += report.ticks;
        c.palpation_time_s += obs.duration;
        c.overruns += report.overruns;
        c.safety_events += report.safety.len();
        c.lost_force_samples += report.lost_samples;
        c.hovered += u32::from(report.hovered);
        self.summary.lateness.extend_from_slice(&report.lateness);
        if obs.hit != 0 {
            if report.waypoints.is_empty() {
                points.push(obs.deepest);
            } else {
                points.extend(report.waypoints.iter().map(|w| w.p));
            }
        }
    }

    /// Records the palpation and, unless it ends the trial, hands the observation to the
    /// sampler at the same time (the two run on their own threads).
    async fn observe(
        &self,
        search: &Addr<SearchActor>,
        number: u32,
        target: GridCell,
        report: PalpationReport,
        (abort, aborts_in_a_row): (Option<String>, u32),
    ) -> Result<(), RuntimeError> {
        let obs = report.observation;
        let device_abort = report.device_abort();
        let fatal = report.fatal.clone();
        let dry_run_contact = report.dry_run_contact.clone();
        let cell = report.observation.cell;
        // Queued at once (actix enqueues on `send`): the recorder writes the palpation while
        // the sampler refits, each on its own thread.
        let recorded = self.recorder.send(Record::Palpation {
            number,
            cell: target,
            report: Box::new(report),
        });
        let limit = self.exp.control.max_consecutive_aborts;
        if let Some(e) = fatal {
            answer(recorded.await)?;
            return Err(e.into());
        }
        if let Some(cause) = dry_run_contact {
            answer(recorded.await)?;
            return Err(RuntimeError::Safety {
                palpation: number,
                cause,
            });
        }
        if let Some(last) = abort.filter(|_| aborts_in_a_row >= limit) {
            answer(recorded.await)?;
            let count = aborts_in_a_row;
            let hint = match device_abort {
                true => "a device stopped answering or reports a fault: check it and its link",
                false => {
                    "the ROI may not lie on the scanned surface, or the strategy cannot reach its cells"
                }
            };
            let hint = hint.to_string();
            return Err(RuntimeError::Aborting { count, last, hint });
        }
        let observed = search.send(Observe(obs));
        let (observed, recorded) = (answer(observed.await), answer(recorded.await));
        recorded?;
        observed?;
        let palpation = number;
        self.event(Event::Observe { palpation, cell }).await?;
        if self.exp.recorder.estimate_every_palpation {
            let estimate = ask(search, Estimate).await?;
            self.record(Record::Estimate {
                palpations: number + 1,
                estimate,
                history: true,
            })
            .await?;
        }
        Ok(())
    }

    /// The sampler's final estimate (recorded).
    async fn estimate(&self, search: &Addr<SearchActor>) -> Result<(), RuntimeError> {
        let estimate = ask(search, Estimate).await?;
        let cells = estimate.len();
        self.event(Event::Estimate { cells }).await?;
        self.record(Record::Estimate {
            palpations: self.summary.counts.palpations,
            estimate,
            history: false,
        })
        .await
    }

    /// The sampler's model behind the final estimate, for `summary.json`.
    async fn sampler_model(&mut self, search: &Addr<SearchActor>) -> Result<(), RuntimeError> {
        let values = ask(search, Model).await?;
        self.summary.sampler_model = values.into_iter().map(|v| (v.name, v.value)).collect();
        Ok(())
    }

    /// Locate: the hits' contacts moved down to the rigid surface under them (recorded).
    async fn locate(&self, hits: &[Hit], grid: &Grid) -> Result<Location, RuntimeError> {
        let located = locate(hits, grid, &self.exp.location);
        let record = &located.record;
        self.event(Event::Locate {
            contacts: record.contacts,
            located: record.located,
            fitted: record.hits.iter().filter(|h| h.fit.is_some()).count(),
            mean_residual_m: record.mean_residual_m,
        })
        .await?;
        self.record(Record::Location(Box::new(record.clone())))
            .await?;
        Ok(located)
    }

    /// Reconstruct: points become a tumor surface (points and mesh recorded): the located
    /// points (the reconstruction), or the raw tip centres (`tip`).
    async fn reconstruct(
        &mut self,
        rec: &Addr<ReconstructionActor>,
        points: &[Vec3],
        grid: &Grid,
        tip: bool,
    ) -> Result<Mesh, RuntimeError> {
        let msg = Reconstruct {
            points: points.to_vec(),
            grid: grid.info,
        };
        let mesh = ask(rec, msg).await?;
        let (cloud, surface) = match tip {
            false => (Cloud::ReconstructionPoints, Surface::Reconstruction),
            true => (Cloud::TipPoints, Surface::TipCentre),
        };
        if !tip {
            let c = &mut self.summary.counts;
            c.reconstruction_points = points.len();
            c.reconstruction_triangles = mesh.triangles.len();
        }
        self.event(Event::Reconstruct {
            surface: surface.stem().to_string(),
            points: points.len(),
            triangles: mesh.triangles.len(),
        })
        .await?;
        let points = points.to_vec();
        self.record(Record::Points { cloud, points }).await?;
        let copy = mesh.clone();
        self.record(Record::Mesh {
            surface,
            mesh: copy,
        })
        .await?;
        Ok(mesh)
    }

    /// Evaluate: scores a reconstruction against the ground truth (the event recorded).
    async fn evaluate(
        &self,
        mesh: &Mesh,
        gt: &Mesh,
        tip: bool,
    ) -> Result<Evaluation, RuntimeError> {
        let e = score(self.exp, mesh, gt)?;
        let (fscore_world, fscore_centred) = (e.world.fscore, e.centred.fscore);
        let event = match tip {
            false => Event::Evaluate {
                fscore_world,
                fscore_centred,
                centroid_error_m: e.world.centroid_error_m,
                chamfer_m: e.world.chamfer_m,
            },
            true => Event::EvaluateTip {
                fscore_world,
                fscore_centred,
            },
        };
        self.event(event).await?;
        Ok(e)
    }
}

/// Scores a reconstruction against the ground truth; no reconstruction at all scores F = 0.
fn score(exp: &Experiment, mesh: &Mesh, gt: &Mesh) -> Result<Evaluation, RuntimeError> {
    let params = EvalParams {
        radius_m: exp.evaluation.radius_m,
        samples: exp.evaluation.samples,
        seed: exp.evaluation.seed,
    };
    if mesh.vertices.is_empty() {
        let nothing = Scores {
            precision: 0.0,
            recall: 0.0,
            fscore: 0.0,
            chamfer_m: f64::NAN,
            centroid_error_m: f64::NAN,
        };
        let gt_points = if gt.triangles.is_empty() {
            gt.vertices.len()
        } else {
            params.samples
        };
        return Ok(Evaluation {
            radius_m: params.radius_m,
            samples: params.samples,
            reconstruction_points: 0,
            ground_truth_points: gt_points,
            reconstruction_source: PointSource::Points,
            ground_truth_source: PointSource::SampledMesh,
            world: nothing,
            centred: nothing,
            exact: None,
        });
    }
    evaluate(mesh, gt, &params).map_err(|e| RuntimeError::Internal(format!("evaluation: {e}")))
}

// ---------------------------------------------------------------------------------------------
// Config

/// `[evaluation]`: how reconstructions are scored against the world's ground truth.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct EvaluationSection {
    /// F-score radius r (m).
    pub radius_m: f64,
    /// Points sampled uniformly by area from each surface.
    pub samples: usize,
    /// Seed of the sampling.
    pub seed: u64,
}

impl Default for EvaluationSection {
    fn default() -> Self {
        Self {
            radius_m: 0.003,
            samples: 10_000,
            seed: 0,
        }
    }
}

impl Validate for EvaluationSection {
    fn validate(&self) -> Result<(), Invalid> {
        positive_up_to("radius_m", self.radius_m, ceiling::RADIUS_M, "m")?;
        count_up_to("samples", self.samples, ceiling::SAMPLES)?;
        Ok(())
    }
}
