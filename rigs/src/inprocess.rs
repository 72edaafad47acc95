//! Mode `inprocess`: plant (1 kHz), actuator (1 kHz) and controller (every
//! `controller_period_ticks`, 100 Hz by default) stepped in one thread with
//! no IPC. The tasks, their typed inputs and the links (with the visibility
//! rule) are the ones the processes use (`hil_core::schedule`); only the
//! transport differs, so a lockstep run over iceoryx2 gives bit-identical
//! signals. The tick order is documented in `hil_core::schedule`.

use actuator_model::task::ActuatorTask;
use controller_rt::task::ControllerTask;
use hil_core::msg::HasHeader;
use hil_core::schedule::{ActuatorInbound, Arrival, ControllerInbound, PlantInbound, Task};
use plant_rt::PlantTask;

use crate::spec::RunSpec;
use crate::trace::RunTrace;

/// Run the scenario in one thread. Deterministic: the same spec gives the
/// same trace, bit for bit.
pub fn run(spec: &RunSpec, session_id: u64) -> anyhow::Result<RunTrace> {
    let mut plant = PlantTask::new(&spec.params, &spec.drive, session_id)?;
    let mut actuator = ActuatorTask::new(&spec.actuator, spec.params.clutch.nominal_clamp_force_n)
        .map_err(anyhow::Error::msg)?;
    let mut controller = ControllerTask::new(
        spec.kind(),
        &spec.controller_params,
        &spec.params,
        spec.drive.gear,
    )
    .map_err(anyhow::Error::msg)?;
    let tick_s = spec.params.sim.tick_s;
    let links = &spec.links;
    let mut plant_in = PlantInbound::new(&links.actuator_plant, &links.controller_plant, tick_s)
        .map_err(anyhow::Error::msg)?;
    let mut actuator_in = ActuatorInbound::new(&links.controller_actuator, tick_s, session_id)
        .map_err(anyhow::Error::msg)?;
    let mut controller_in = ControllerInbound::new(&links.sensors_controller, tick_s, session_id)
        .map_err(anyhow::Error::msg)?;
    let controller_every = controller.period_ticks();

    let ticks = plant.total_ticks() as usize;
    let mut trace = RunTrace {
        sensors: Vec::with_capacity(ticks),
        plant: Vec::with_capacity(ticks),
        actuator: Vec::with_capacity(ticks),
        controller: Vec::with_capacity(ticks / controller_every as usize + 1),
        commands: Vec::with_capacity(ticks / controller_every as usize + 1),
    };
    // In-memory transport: every message is "received" when it is sent, with
    // its own tick (the visibility rule then applies the link's lag).
    let at = Arrival::Stamped;
    // Every topic numbered as the processes' publishers number it, so the
    // consumption map (`Consumed`) is the one a lockstep run records.
    let mut seq = Numbering::default();
    while !plant.done() {
        let k = plant.tick();
        let sensors = seq.sensors.number(plant.sample(k, 0));
        actuator_in.see_sensors(sensors.header);
        let act = seq
            .actuator
            .number(actuator.step(k, &actuator_in.inputs(k), 0));
        plant_in.actuator.accept(at, act);
        controller_in.accept(at, sensors);
        if k % controller_every == 0 {
            let out = controller.step(k, &controller_in.inputs(k), 0);
            let command = seq.command.number(out.command);
            actuator_in.command.accept(at, command);
            plant_in.command.accept(at, command);
            trace
                .controller
                .extend(out.state.map(|s| seq.controller.number(s)));
            trace.commands.push(command);
        }
        let out = plant.step(k, &plant_in.inputs(k), 0);
        trace.sensors.push(sensors);
        trace.actuator.push(act);
        trace.plant.push(seq.plant.number(out.state));
    }
    Ok(trace)
}

/// A sender's own count on one topic (what `runner::CountedPublisher`
/// writes into `header.seq`).
#[derive(Debug, Clone, Copy, Default)]
pub struct Seq(u64);

impl Seq {
    /// `v` with the next number in its header.
    pub fn number<T: HasHeader>(&mut self, mut v: T) -> T {
        v.header_mut().seq = self.0 as u32;
        self.0 += 1;
        v
    }
}

/// One [`Seq`] per topic.
#[derive(Debug, Clone, Copy, Default)]
pub struct Numbering {
    pub sensors: Seq,
    pub plant: Seq,
    pub actuator: Seq,
    pub command: Seq,
    pub controller: Seq,
}

/// Metrics and warnings of many in-process runs, spread over the cores
/// (each run is deterministic, so the order they run in does not matter);
/// in the order of `specs`.
pub fn analyse_many(specs: &[RunSpec]) -> anyhow::Result<Vec<crate::metrics::Analysis>> {
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(specs.len().max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut done: Vec<(usize, anyhow::Result<crate::metrics::Analysis>)> =
        std::thread::scope(|scope| {
            let workers: Vec<_> = (0..threads)
                .map(|_| {
                    scope.spawn(|| {
                        let mut out = Vec::new();
                        loop {
                            let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            let Some(spec) = specs.get(i) else { break };
                            out.push((i, run(spec, 1).map(|t| t.analyse(spec))));
                        }
                        out
                    })
                })
                .collect();
            workers
                .into_iter()
                .flat_map(|w| w.join().expect("a run panicked"))
                .collect()
        });
    done.sort_by_key(|(i, _)| *i);
    done.into_iter().map(|(_, r)| r).collect()
}
