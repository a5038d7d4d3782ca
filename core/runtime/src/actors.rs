//! The stage actors. Each owns one plugin handle and answers at the palpation rate; the trial
//! driver ([`crate::experiment`]) sends them the messages of one palpation cycle in order:
//! capture → register → (propose → palpate → observe)* → estimate → reconstruct → model.

use std::sync::Arc;

use actix::prelude::*;
use crossbeam::channel::Sender;
use seebelow_sdk::*;

use crate::calibration::Calibration;
use crate::control::{Job, PalpationReport, PalpationRequest};
use crate::error::RuntimeError;
use crate::plugin::{ReconstructorHandle, RegistrationHandle, SamplerHandle, SceneHandle};

/// Captures a point cloud, in the base frame.
#[derive(Message)]
#[rtype(result = "Result<Vec<Vec3>, RuntimeError>")]
pub struct Capture;

/// The sensing stage: the scene source, and the calibration that maps its camera frame to the
/// base frame.
pub struct SensingActor(pub SceneHandle, pub Calibration);

impl Actor for SensingActor {
    type Context = actix::Context<Self>;
}

impl Handler<Capture> for SensingActor {
    type Result = Result<Vec<Vec3>, RuntimeError>;
    fn handle(&mut self, _: Capture, _: &mut Self::Context) -> Self::Result {
        let points = self.0.capture()?;
        let frame = self.0.frame()?;
        Ok(self.1.cloud_to_base(points, frame))
    }
}

/// Registers a cloud.
#[derive(Message)]
#[rtype(result = "Result<RegistrationResult, RuntimeError>")]
pub struct Register(pub Vec<Vec3>);

/// The registration stage.
pub struct RegistrationActor(pub RegistrationHandle);

impl Actor for RegistrationActor {
    type Context = actix::Context<Self>;
}

impl Handler<Register> for RegistrationActor {
    type Result = Result<RegistrationResult, RuntimeError>;
    fn handle(&mut self, msg: Register, _: &mut Self::Context) -> Self::Result {
        Ok(self.0.register(&msg.0)?)
    }
}

/// Asks for the next cell.
#[derive(Message)]
#[rtype(result = "Result<Proposal, RuntimeError>")]
pub struct Propose;

/// Hands an observation to the sampler.
#[derive(Message)]
#[rtype(result = "Result<(), RuntimeError>")]
pub struct Observe(pub Observation);

/// Asks for the sampler's estimate.
#[derive(Message)]
#[rtype(result = "Result<Vec<CellEstimate>, RuntimeError>")]
pub struct Estimate;

/// Asks for the named numbers describing the sampler's model.
#[derive(Message)]
#[rtype(result = "Result<Vec<ModelValue>, RuntimeError>")]
pub struct Model;

/// The search stage: the sampler, the grid and the history of observations.
pub struct SearchActor {
    /// The sampler.
    pub sampler: SamplerHandle,
    /// The surface grid.
    pub grid: Arc<Grid>,
    /// Every observation so far, in order.
    pub history: Vec<Observation>,
}

impl Actor for SearchActor {
    type Context = actix::Context<Self>;
}

impl Handler<Propose> for SearchActor {
    type Result = Result<Proposal, RuntimeError>;
    fn handle(&mut self, _: Propose, _: &mut Self::Context) -> Self::Result {
        Ok(self.sampler.propose(&self.grid.view(), &self.history)?)
    }
}

impl Handler<Observe> for SearchActor {
    type Result = Result<(), RuntimeError>;
    fn handle(&mut self, msg: Observe, _: &mut Self::Context) -> Self::Result {
        self.history.push(msg.0);
        Ok(self.sampler.observe(&msg.0)?)
    }
}

impl Handler<Estimate> for SearchActor {
    type Result = Result<Vec<CellEstimate>, RuntimeError>;
    fn handle(&mut self, _: Estimate, _: &mut Self::Context) -> Self::Result {
        Ok(self.sampler.estimate(&self.grid.view())?)
    }
}

impl Handler<Model> for SearchActor {
    type Result = Result<Vec<ModelValue>, RuntimeError>;
    fn handle(&mut self, _: Model, _: &mut Self::Context) -> Self::Result {
        Ok(self.sampler.model()?)
    }
}

/// Runs one palpation on the control thread.
#[derive(Message)]
#[rtype(result = "Result<PalpationReport, RuntimeError>")]
pub struct Palpate(pub PalpationRequest);

/// Closes the control thread's job channel, so the thread ends, and stops the actor.
#[derive(Message)]
#[rtype(result = "()")]
pub struct Shutdown;

/// The control stage: a front for the control thread.
pub struct ControlActor {
    /// Job channel of the control thread (`None` once shut down).
    pub jobs: Option<Sender<Job>>,
}

impl Handler<Shutdown> for ControlActor {
    type Result = ();
    fn handle(&mut self, _: Shutdown, ctx: &mut Self::Context) {
        self.jobs = None;
        ctx.stop();
    }
}

impl Actor for ControlActor {
    type Context = actix::Context<Self>;
}

impl Handler<Palpate> for ControlActor {
    type Result = ResponseFuture<Result<PalpationReport, RuntimeError>>;
    fn handle(&mut self, msg: Palpate, _: &mut Self::Context) -> Self::Result {
        let (tx, rx) = tokio::sync::oneshot::channel();
        let sent = match &self.jobs {
            Some(jobs) => jobs.send((msg.0, tx)).is_ok(),
            None => false,
        };
        Box::pin(async move {
            if !sent {
                return Err(RuntimeError::Internal(
                    "the control thread has stopped".into(),
                ));
            }
            rx.await
                .map_err(|_| RuntimeError::Internal("the control thread died".into()))?
        })
    }
}

/// Reconstructs the tumor surface.
#[derive(Message)]
#[rtype(result = "Result<Mesh, RuntimeError>")]
pub struct Reconstruct {
    /// Palpation points (m).
    pub points: Vec<Vec3>,
    /// The grid's geometry.
    pub grid: GridInfo,
}

/// The reconstruction stage.
pub struct ReconstructionActor(pub ReconstructorHandle);

impl Actor for ReconstructionActor {
    type Context = actix::Context<Self>;
}

impl Handler<Reconstruct> for ReconstructionActor {
    type Result = Result<Mesh, RuntimeError>;
    fn handle(&mut self, msg: Reconstruct, _: &mut Self::Context) -> Self::Result {
        Ok(self.0.reconstruct(&msg.points, &msg.grid)?)
    }
}
