//! One task's recorded steps re-executed, life by life, the same way for
//! every task slot ([`ReplayedTask`]): its inbound links are the topology's,
//! in a fresh `System` per life (the task as the run built it, its links'
//! value faults without their timing); each step waits until every sample
//! it consumed has been replayed, then gets exactly those, at its own tick.

use std::ops::Range;

use hil_core::msg::HasHeader;
use hil_core::schedule::Arrival;
use hil_core::system::Message;
use hil_core::topology::{LinkSpec, Stage, TaskId, Topic, Topology};

use super::error::{bad, BadRecording};
use super::published::Published;
use super::recorded::{self, in_send_order, messages, topic_name};
use super::tasks::{ConsumedField, ReplayedTask};
use crate::inprocess::{Numbering, RunSystem};
use crate::spec::RunSpec;
use crate::trace::RunTrace;

/// What every task's replay shares.
pub(super) struct Run<'a> {
    /// The run's spec with its links untimed ([`hil_core::link::Links::untimed`]).
    pub spec: &'a RunSpec,
    pub rec: &'a RunTrace,
    pub session: u64,
    pub topology: Topology,
}

/// What the replay loop asks of each task (object-safe: the loop holds
/// every slot's side by side).
pub(super) trait Replaying {
    /// Runs every step whose inputs have been replayed; false: none could.
    fn advance(&mut self, out: &mut Published) -> Result<bool, BadRecording>;
    /// Recorded steps not replayed (their inputs are not in the recording).
    fn left(&self) -> usize;
}

/// The replay of task slot `task`: `None` for an external process, whose
/// recorded outputs go into `out` as they were (an opaque task).
pub(super) fn replaying<'a, R: ReplayedTask + 'a>(
    task: R,
    run: &'a Run<'a>,
    out: &mut Published,
    not_exact: &mut Vec<String>,
) -> Result<Option<Box<dyn Replaying + 'a>>, BadRecording> {
    if R::opaque(run.spec) {
        feed_back::<R>(run, out)?;
        return Ok(None);
    }
    Ok(Some(Box::new(TaskReplay::new(task, run, not_exact)?)))
}

/// An opaque task's recorded outputs, unchanged. Those a link consumes must
/// each be named uniquely by their header's (seq, tick), which is how the
/// consumers' map names them.
fn feed_back<R: ReplayedTask>(run: &Run, out: &mut Published) -> Result<(), BadRecording> {
    let produced = Topic::ALL
        .into_iter()
        .filter(|t| t.producer().task() == R::TASK);
    for t in produced {
        if !run.topology.links.iter().any(|l| l.topic == t) {
            // Nothing reads it: as recorded, in the recording's order.
            run.rec
                .messages()
                .filter(|m| m.topic() == t)
                .for_each(|m| _ = out.push(m));
            continue;
        }
        for m in messages(run.rec, t) {
            if !out.push(m) {
                let h = m.header();
                return Err(bad(format!(
                    "{}: two messages of the external process carry seq {} and tick {}: header.seq must be its own count of messages on the topic (docs/bus.md), else the consumption map cannot tell them apart; the run cannot be replayed",
                    topic_name(t),
                    h.seq,
                    h.tick
                )));
            }
        }
    }
    Ok(())
}

/// One inbound link of the task and what it delivered at the last step.
struct InLink<S> {
    spec: LinkSpec,
    consumed: ConsumedField<S>,
    /// The producer sample the previous step used (its index in `Published`).
    held: Option<usize>,
}

struct TaskReplay<'a, R: ReplayedTask> {
    task: R,
    run: &'a Run<'a>,
    /// Its recorded steps in send order, and the lives they fall into.
    steps: Vec<R::Step>,
    lives: Vec<Range<usize>>,
    life: usize,
    /// The next recorded step to replay.
    next: usize,
    /// Stamps of its recorded samples, for a task with a `Stage::Sample`:
    /// sample i is taken right before step i.
    sample_stamps: Option<Vec<u64>>,
    sampled: usize,
    /// This life's process: the task and its inbound links.
    system: RunSystem,
    numbering: Numbering,
    inbound: Vec<InLink<R::Step>>,
    replayed: usize,
}

impl<'a, R: ReplayedTask> TaskReplay<'a, R> {
    fn new(task: R, run: &'a Run<'a>, not_exact: &mut Vec<String>) -> Result<Self, BadRecording> {
        let steps = in_send_order(R::recorded(run.rec), |s| s.header());
        let lives = recorded::lives(R::STEPS, &steps, |s| s.header())?;
        let name = R::TASK.name();
        if !R::RESTARTS && lives.len() > 1 {
            return Err(bad(format!(
                "{}: the {name} restarted; a {name} cannot be replayed across a restart",
                topic_name(R::STEPS)
            )));
        }
        let sampled_topic = Topic::ALL
            .into_iter()
            .find(|t| t.producer() == Stage::Sample(R::TASK));
        let sample_stamps = match sampled_topic {
            None => None,
            Some(t) => {
                let samples = messages(run.rec, t);
                recorded::lives(t, &samples, Message::header)?;
                if samples.len() < steps.len() {
                    return Err(bad(format!(
                        "{}: {} samples for {} {name} steps: the recording lost samples",
                        topic_name(t),
                        samples.len(),
                        steps.len()
                    )));
                }
                Some(samples.iter().map(|m| m.header().sent_ns).collect())
            }
        };
        let mut inbound = Vec::new();
        for l in run.topology.links.iter().filter(|l| l.to == R::TASK) {
            let Some(consumed) = R::consumed(l.id) else {
                return Err(bad(format!(
                    "{}: the {name} records no sample it used on link {} (docs/bus.md): it cannot be replayed",
                    topic_name(R::STEPS),
                    link_name(l)
                )));
            };
            inbound.push(InLink {
                spec: *l,
                consumed,
                held: None,
            });
        }
        let stamped = steps.iter().any(|s| s.header().sent_ns > 0);
        for l in &inbound {
            let Some(section) = l.spec.faults else {
                continue;
            };
            let faults = l.spec.faults_in(&run.spec.links).map_err(bad)?;
            if faults.stuck_from_s.is_some() && stamped && !R::STEPS_AT_WALL_TICK {
                not_exact.push(format!(
                    "[links.{section}] stuck_from_s: the receiver's wall tick is not recorded, the freeze is replayed at its step tick"
                ));
            }
        }
        Ok(TaskReplay {
            system: life_system(run, R::TASK)?,
            task,
            run,
            steps,
            next: lives.first().map_or(0, |l| l.start),
            lives,
            life: 0,
            sample_stamps,
            sampled: 0,
            numbering: Numbering::default(),
            inbound,
            replayed: 0,
        })
    }

    /// A restarted process: a fresh task and fresh inbound links.
    fn start_life(&mut self, start: usize) -> Result<(), BadRecording> {
        self.system = life_system(self.run, R::TASK)?;
        self.numbering = Numbering::default();
        self.next = start;
        for l in &mut self.inbound {
            l.held = None;
        }
        Ok(())
    }

    fn publish(numbering: &mut Numbering, out: &mut Published, mut msg: Message) {
        numbering.number(&mut msg);
        out.push(msg);
    }

    /// The producer sample each inbound link delivered to `step` (`None`:
    /// none yet); `Err(())`: one is not replayed yet.
    fn consumed_samples(&self, step: &R::Step, out: &Published) -> Result<Vec<Option<usize>>, ()> {
        self.inbound
            .iter()
            .map(|l| match (l.consumed)(step).key() {
                None => Ok(None),
                Some(key) => out.position(l.spec.topic, key).map(Some).ok_or(()),
            })
            .collect()
    }
}

impl<R: ReplayedTask> Replaying for TaskReplay<'_, R> {
    fn advance(&mut self, out: &mut Published) -> Result<bool, BadRecording> {
        let mut progress = false;
        while self.life < self.lives.len() {
            if self.next == self.lives[self.life].end {
                self.life += 1;
                if let Some(l) = self.lives.get(self.life) {
                    self.start_life(l.start)?;
                }
                continue;
            }
            // The sample comes before the step's inputs (a consumer of it
            // may be what the step waits for).
            if let Some(stamps) = &self.sample_stamps {
                if self.sampled == self.next {
                    if let Some(s) = R::sample(&mut self.system, stamps[self.sampled]) {
                        Self::publish(&mut self.numbering, out, s);
                    }
                    self.sampled += 1;
                    progress = true;
                }
            }
            let recorded = self.steps[self.next];
            let Ok(samples) = self.consumed_samples(&recorded, out) else {
                break;
            };
            let k = R::tick(&self.system, &recorded);
            // Each sample the step used reaches its link at the step's own
            // tick: the recording says it had arrived by then.
            let arrival = Arrival::Drained { wall_tick: k };
            for (l, sample) in self.inbound.iter_mut().zip(&samples) {
                let Some(i) = *sample else { continue };
                match l.held {
                    Some(h) if h == i => continue,
                    Some(h) if i < h => {
                        return Err(bad(format!(
                            "{}: a step used producer sample #{i} after #{h}: the consumption map is not in send order",
                            link_name(&l.spec)
                        )))
                    }
                    _ => {}
                }
                self.system.accept(arrival, out.get(l.spec.topic, i));
                l.held = Some(i);
            }
            let (numbering, system) = (&mut self.numbering, &mut self.system);
            let stepped = self.task.step(system, k, &recorded, &mut |m| {
                Self::publish(numbering, out, m)
            });
            let Some(step) = stepped else { break };
            // The step consumed what the recorded one did, else its links
            // are not the run's (one drops what the run's delivered).
            for l in &self.inbound {
                let (got, want) = ((l.consumed)(&step), (l.consumed)(&recorded));
                if got != want {
                    return Err(bad(format!(
                        "{}: the replayed step at tick {k} used {} where the recorded one used {}: the link's faults ([links]) differ from the run's, or the recording is not of this run",
                        link_name(&l.spec),
                        sample_name(got),
                        sample_name(want)
                    )));
                }
            }
            Self::publish(&mut self.numbering, out, R::message(step));
            self.next += 1;
            self.replayed += 1;
            progress = true;
        }
        Ok(progress)
    }

    fn left(&self) -> usize {
        self.steps.len() - self.replayed
    }
}

/// A link as the user names it: its `[links.*]` section, else its id.
fn link_name(l: &LinkSpec) -> String {
    l.faults
        .map_or_else(|| format!("{:?}", l.id), |f| format!("links.{f}"))
}

fn sample_name(c: hil_core::msg::Consumed) -> String {
    c.key().map_or("no sample".into(), |(seq, tick)| {
        format!("sample seq {seq} tick {tick}")
    })
}

/// A process running only `task`, as the run built it, with fresh inbound links.
fn life_system(run: &Run, task: TaskId) -> Result<RunSystem, BadRecording> {
    crate::inprocess::process_system(run.spec, run.session, run.topology, task)
        .map_err(|e| bad(format!("{e:#}")))
}
