//! A valve run: the body's lifecycle ([`crate::Body::begin_step`] → iterations →
//! `commit`) over the scene's steps, standalone (no fluid: the multipliers zero, a free
//! torsional oscillator) or as a process of the coupler's fictitious-domain scheme.
//!
//! Serve mode. Ready: `report = ["residual", "converged", "speed", "closed"]` (the
//! body's residual before the update, 1 when it is the round-off of its terms, the
//! largest interface speed, 1 when the step began with the valve held on its closing
//! stop), `outputs = ["geometry", "velocity", "compliance"]`, `interface = "polyline"`
//! and the coordinates of the vertices (x y z per vertex). Per Solve the coupler sends a
//! Traction — the multipliers λ, 2 per segment — and from the second iteration of a step
//! a Response — the correction δλ of the last multiplier solve; the valve answers with
//! the Geometry of the step's interface (x y z per vertex), the Velocity `g_j = ∫ v_s dΓ`
//! (2 per segment) after its update, and the Compliance `B K_s⁻¹ Bᵀ` (row-major, one
//! row per multiplier unknown) — unless `valve.compliance = false` makes it a black box
//! (Ready's outputs without "compliance"; the coupler's interface quasi-Newton) — or
//! `[serve] compliance = "operator"` (the coupler's Krylov multiplier solve) has it
//! answer Compliance requests, a direction each, with `B K_s⁻¹ Bᵀ d` instead.
//!
//! Output directory: `summary.json` ([`Summary`]), `history.csv` (one row per step:
//! [`HEADER`]), `valve-NNNNN.vtu` + `valve.pvd` (the polyline with its velocity and the
//! multiplier per segment, the traction on the fluid) where `valve.output` makes them due.

use crate::{Body, Scene};
use fem::Error;
use serde::Serialize;
use std::path::Path;
use std::time::Instant;
use wire::checkpoint::Checkpoint;
use wire::serve::{Lifecycle, Participant, Ready};
use wire::{Kind, Message};

/// The columns of `history.csv`.
pub const HEADER: &str =
    "step,t,angle_deg,angular_velocity,moment,force_x,force_y,on_stop,iterations";

#[derive(Clone, Debug, Serialize, Default)]
pub struct Summary {
    pub scene: String,
    pub motion: String,
    pub segments: usize,
    pub steps: usize,
    /// body iterations (one per Newton iteration of the coupled step)
    pub iterations: usize,
    pub angle_deg: f64,
    pub min_angle_deg: f64,
    pub max_angle_deg: f64,
    pub max_angular_velocity: f64,
    /// steps that ended on a stop
    pub steps_on_stop: usize,
    /// the fluid's moment about the hinge and force on the body at the last step
    pub moment: f64,
    pub force: [f64; 2],
    pub wall_s: f64,
}

pub struct ValveRun {
    pub body: Body,
    name: String,
    out: fem::io::OutputDir,
    csv: Option<fem::io::CsvLog>,
    steps: usize,
    dt: f64,
    done: usize,
    coupled: bool,
    iterations: usize,
    step_iterations: usize,
    angles: [f64; 2],
    max_omega: f64,
    steps_on_stop: usize,
    start: Instant,
    identity: toml::Table,
    schedule: Option<fem::scene::CheckpointSchedule>,
    /// the last iteration's outputs
    last: Option<crate::Iteration>,
    /// whether the Ready offers the compliance (`valve.compliance`)
    gives_compliance: bool,
    /// the compliance as an operator (`[serve] compliance = "operator"`: the coupler's
    /// Krylov multiplier solve)
    operator: bool,
}

impl ValveRun {
    pub fn new(scene: &Scene, out: Option<&Path>) -> Result<ValveRun, Error> {
        let h = &scene.scene;
        let dt = h.t_end / h.steps.max(1) as f64;
        if !(dt > 0.0) {
            return Err(Error::new(format!(
                "scene.t_end = {} and scene.steps = {}: the valve needs a positive time step",
                h.t_end, h.steps
            )));
        }
        let out = fem::io::OutputDir::create(
            out,
            "valve",
            &scene.valve.output,
            1,
            &["velocity", "multiplier"],
        )?;
        let csv = match out.dir() {
            Some(d) => Some(fem::io::CsvLog::create(d, "history.csv", HEADER)?),
            None => None,
        };
        Ok(ValveRun {
            body: Body::new(&scene.valve),
            name: h.name.clone(),
            out,
            csv,
            steps: h.steps,
            dt,
            done: 0,
            coupled: false,
            iterations: 0,
            step_iterations: 0,
            angles: [0.0; 2],
            max_omega: 0.0,
            steps_on_stop: 0,
            start: Instant::now(),
            identity: scene.identity.clone(),
            schedule: h.checkpoint.clone(),
            last: None,
            gives_compliance: scene.valve.compliance.unwrap_or(true),
            operator: false,
        })
    }

    fn frame(&mut self) -> Result<(), Error> {
        let vertices = self.body.vertices();
        let lambda = self.body.lambda.clone();
        let velocity: Vec<f64> = vertices
            .iter()
            .flat_map(|x| {
                let v = self.body.velocity_at(*x);
                [v[0], v[1], 0.0]
            })
            .collect();
        let body = &self.body;
        let (k, n, t) = (self.done, self.steps, body.t);
        self.out.frame((k, n), k, t, |f| {
            let nodes: Vec<[f64; 3]> = vertices.iter().map(|x| [x[0], x[1], 0.0]).collect();
            let cells: Vec<(u8, Vec<usize>)> =
                (0..body.segments()).map(|j| (3, vec![j, j + 1])).collect();
            let multiplier: Vec<f64> = lambda.chunks(2).flat_map(|l| [l[0], l[1], 0.0]).collect();
            f.write_cells(
                &nodes,
                &cells,
                &[fem::io::vtu::Field {
                    name: "velocity",
                    ncomp: 3,
                    values: &velocity,
                }],
                &[fem::io::vtu::Field {
                    name: "multiplier",
                    ncomp: 3,
                    values: &multiplier,
                }],
            )
        })
    }
}

impl Lifecycle for ValveRun {
    type Error = Error;
    type Summary = Summary;

    fn steps(&self) -> usize {
        self.steps
    }

    fn time(&self) -> f64 {
        self.body.t + self.body.step_dt().unwrap_or(0.0)
    }

    fn begin_step(&mut self) -> Result<(), Error> {
        if self.done == self.steps {
            return Err(Error::new(format!(
                "begin_step: all {} steps of the run are done",
                self.steps
            )));
        }
        self.body.begin_step(self.dt);
        self.step_iterations = 0;
        Ok(())
    }

    /// Standalone: no fluid, the multipliers zero; the law is linear, one iteration.
    fn solve(&mut self) -> Result<usize, Error> {
        let zero = vec![0.0; self.body.len()];
        let it = self.body.iterate(&zero, None)?;
        self.last = Some(it);
        self.iterations += 1;
        self.step_iterations += 1;
        Ok(1)
    }

    fn rollback(&mut self) {
        self.body.rollback();
        self.step_iterations = 0;
    }

    fn commit(&mut self) -> Result<(), Error> {
        self.body.commit()?;
        self.done += 1;
        let b = &self.body;
        let deg = b.theta.to_degrees();
        self.angles = if self.done == 1 {
            [deg.min(0.0), deg.max(0.0)]
        } else {
            [self.angles[0].min(deg), self.angles[1].max(deg)]
        };
        self.max_omega = self.max_omega.max(b.omega.abs());
        self.steps_on_stop += usize::from(b.on_stop);
        let (m, f) = (b.moment, b.force);
        if let Some(csv) = &mut self.csv {
            csv.row(&format!(
                "{},{:e},{:e},{:e},{m:e},{:e},{:e},{},{}",
                self.done,
                b.t,
                deg,
                b.omega,
                f[0],
                f[1],
                u8::from(b.on_stop),
                self.step_iterations
            ))?;
        }
        self.frame()
    }

    fn finish(&mut self) -> Result<Summary, Error> {
        let b = &self.body;
        let s = Summary {
            scene: self.name.clone(),
            motion: format!("{:?}", b.motion).to_lowercase(),
            segments: b.segments(),
            steps: self.done,
            iterations: self.iterations,
            angle_deg: b.theta.to_degrees(),
            min_angle_deg: self.angles[0],
            max_angle_deg: self.angles[1],
            max_angular_velocity: self.max_omega,
            steps_on_stop: self.steps_on_stop,
            moment: b.moment,
            force: b.force,
            wall_s: self.start.elapsed().as_secs_f64(),
        };
        self.out.summary(&s)?;
        Ok(s)
    }

    fn done(&self) -> usize {
        self.done
    }

    fn checkpoint_due(&self, step: usize) -> bool {
        self.schedule.as_ref().is_some_and(|s| s.due(step))
    }

    fn checkpoint(&self) -> Result<Checkpoint, String> {
        let b = &self.body;
        let mut c = Checkpoint::new(
            "valve",
            &self.name,
            self.identity.clone(),
            self.done,
            b.t,
            self.dt,
        );
        c.put(
            "body",
            &[
                b.t,
                b.theta,
                b.omega,
                b.offset[0],
                b.offset[1],
                f64::from(u8::from(b.on_stop)),
                b.moment,
                b.force[0],
                b.force[1],
            ],
        );
        c.put("lambda", &b.lambda);
        c.put(
            "run",
            &[
                self.iterations as f64,
                self.angles[0],
                self.angles[1],
                self.max_omega,
                self.steps_on_stop as f64,
            ],
        );
        c.put_number("coupled", f64::from(u8::from(self.coupled)));
        Ok(c)
    }

    fn restore(&mut self, c: &Checkpoint) -> Result<(), String> {
        c.check("valve", &self.identity, self.dt, self.steps)?;
        c.same_coupling(self.coupled)?;
        let v = c.get("body", Some(9))?;
        let b = &mut self.body;
        (b.t, b.theta, b.omega, b.offset) = (v[0], v[1], v[2], [v[3], v[4]]);
        b.on_stop = v[5] != 0.0;
        (b.moment, b.force) = (v[6], [v[7], v[8]]);
        b.lambda = c.get("lambda", Some(b.len()))?.to_vec();
        let r = c.get("run", Some(5))?;
        self.iterations = r[0] as usize;
        self.angles = [r[1], r[2]];
        self.max_omega = r[3];
        self.steps_on_stop = r[4] as usize;
        self.done = c.step;
        self.out.resume(c.time);
        Ok(())
    }
}

impl Participant for ValveRun {
    fn ready(&self) -> Ready {
        Ready {
            steps: self.steps,
            report: vec![
                "residual".into(),
                "converged".into(),
                "speed".into(),
                "closed".into(),
            ],
            outputs: if self.gives_compliance && !self.operator {
                vec![Kind::Geometry, Kind::Velocity, Kind::Compliance]
            } else {
                vec![Kind::Geometry, Kind::Velocity]
            },
            interface: "polyline".into(),
            coordinates: xyz(&self.body.vertices()),
            mesh_nodes: 0,
            mesh_checksum: 0,
        }
    }

    fn solve_with(&mut self, data: &[Message]) -> Result<Vec<f64>, String> {
        let (lambda, correction) = wire::serve::multipliers(data, "the valve")?;
        let it = self.body.iterate(lambda, correction).map_err(|e| e.0)?;
        self.iterations += 1;
        self.step_iterations += 1;
        let speed = it
            .velocity
            .chunks(2)
            .zip(self.body.step_vertices().windows(2))
            .map(|(g, w)| {
                let l = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
                (g[0] * g[0] + g[1] * g[1]).sqrt() / l
            })
            .fold(0.0, f64::max);
        let numbers = vec![
            it.residual,
            f64::from(u8::from(it.converged())),
            speed,
            f64::from(u8::from(self.body.closed())),
        ];
        self.last = Some(it);
        Ok(numbers)
    }

    fn apply_compliance(&mut self, d: &[f64]) -> Result<Vec<f64>, String> {
        if !self.operator {
            return Err(format!(
                "a Compliance request ({} values): the valve gives its compliance as an operator only with [serve] compliance = \"operator\"",
                d.len()
            ));
        }
        let it = self
            .last
            .as_ref()
            .ok_or("a compliance request before a solve")?;
        it.apply_compliance(d).map_err(|e| e.0)
    }

    fn outputs(&mut self) -> Result<Vec<(Kind, Vec<f64>)>, String> {
        let it = self.last.as_ref().ok_or("outputs before a solve")?;
        let mut out = vec![
            (Kind::Geometry, xyz(&self.body.step_vertices())),
            (Kind::Velocity, it.velocity.clone()),
        ];
        if self.gives_compliance && !self.operator {
            out.push((Kind::Compliance, it.compliance()));
        }
        Ok(out)
    }
}

fn xyz(v: &[[f64; 2]]) -> Vec<f64> {
    v.iter().flat_map(|x| [x[0], x[1], 0.0]).collect()
}

/// What this process can do (sent in Hello).
pub const CAPABILITIES: &str =
    "valve protocol=2 capabilities=setup,step,rollback,checkpoint,summary,multiplier,compliance_operator";

/// Serve run `run_id` as process `name`.
pub fn serve(run_id: u64, name: &str, timeout: std::time::Duration) -> Result<(), Error> {
    wire::serve::serve(run_id, name, CAPABILITIES, timeout, |text, out| {
        let scene =
            Scene::parse_section(text, "setup from the coupler", &[], name).map_err(|e| e.0)?;
        let mut run = ValveRun::new(&scene, out.as_deref()).map_err(|e| e.0)?;
        run.coupled = true;
        run.operator = wire::serve::compliance_operator(text)?;
        if run.operator && !run.gives_compliance {
            return Err(format!(
                "{name}: valve.compliance = false (a black box) and coupling.multiplier_solve = \"krylov\": the Krylov multiplier solve needs every body's compliance operator"
            ));
        }
        Ok(run)
    })
    .map_err(Error::new)
}
